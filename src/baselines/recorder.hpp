#pragma once
// Internal: the bookkeeping every baseline shares with the uslc tuner: run an experiment,
// evaluate it as the tuner does, keep the best so far, log the cycle, test the stop rules.

#include <algorithm>
#include <cmath>
#include <string>

#include "uslc/tuning/tuner.hpp"

namespace uslc::detail {

class Recorder {
 public:
  Recorder(Environment& env, const PidGains& initial, const TunerSettings& s, const CycleCallback& cb)
      : env_(env), s_(s), cb_(cb) {
    s_.validate();
    result_.initial_gains = initial;
    result_.best_gains = initial;
  }

  //! Runs one experiment and logs it; returns its record (valid until the next call).
  const CycleRecord& run(const PidGains& gains, Move move, double step = 0.0) {
    StepResponse r = env_.run(gains);
    CycleRecord rec;
    rec.cycle = static_cast<int>(result_.history.size());
    rec.gains = gains;
    rec.diverged = r.diverged;
    EvaluationOptions options;
    options.cost = s_.cost;
    rec.evaluation = evaluate_response(r.sampled(), options);
    rec.evaluation.cost = tuning_cost(rec.evaluation, s_, r.duration - r.t0, r.amplitude);
    rec.cost = rec.evaluation.cost;
    rec.move = move;
    rec.step = step;
    rec.next = gains;
    const double os = rec.evaluation.standard.overshoot;
    result_.max_overshoot_during_learning =
        std::max(result_.max_overshoot_during_learning, std::isfinite(os) ? os : 1e6);
    const bool first = rec.cycle == 0;
    if (first) {
      result_.initial = rec.evaluation;
      result_.initial_cost = rec.cost;
    }
    rec.accepted = first || (!rec.diverged && rec.cost < result_.best_cost);
    if (rec.accepted) {
      result_.best_gains = gains;
      result_.best = rec.evaluation;
      result_.best_cost = rec.cost;
      best_diverged_ = rec.diverged;
    }
    rec.best_cost = result_.best_cost;
    amplitude_ = r.amplitude;
    result_.history.push_back(std::move(rec));
    result_.responses.push_back(std::move(r));
    if (cb_) cb_(result_.history.back());
    return result_.history.back();
  }

  //! The stop rule of the tuner on the best so far: threshold, target, cycles or none.
  StopReason stop_reason() const {
    if (!best_diverged_ && !result_.history.empty()) {
      if (result_.best_cost <= s_.threshold) return StopReason::threshold;
      if (s_.stop_when_target_met && target_met(result_.best, s_, amplitude_))
        return StopReason::target;
    }
    if (experiments() >= s_.max_cycles) return StopReason::cycles;
    return StopReason::none;
  }

  int experiments() const { return static_cast<int>(result_.history.size()); }
  const TuningResult& result() const { return result_; }
  const StepResponse& last_response() const { return result_.responses.back(); }
  const TunerSettings& settings() const { return s_; }

  //! Closes the run: the stop reason (the given one if no rule fired) and the counts.
  TuningResult finish(StopReason fallback_reason, std::string detail = {}) {
    StopReason reason = stop_reason();
    if (reason == StopReason::none) reason = fallback_reason, result_.stop_detail = std::move(detail);
    result_.stop_reason = reason;
    result_.converged = reason == StopReason::threshold || reason == StopReason::target;
    result_.cycles = experiments();
    result_.experiments = experiments();
    return std::move(result_);
  }

 private:
  Environment& env_;
  TunerSettings s_;
  const CycleCallback& cb_;
  TuningResult result_;
  bool best_diverged_ = false;
  double amplitude_ = 1.0;
};

}  // namespace uslc::detail
