#include "uslc/tuning/tuner.hpp"

#include <algorithm>
#include <cmath>
#include <memory>
#include <stdexcept>
#include <string>

#include "uslc/support/shown_input.hpp"
#include "uslc/tuning/evaluator.hpp"
#include "uslc/tuning/guard.hpp"
#include "uslc/tuning/plan.hpp"

namespace uslc {

void TunerSettings::validate() const {
  auto require = [](bool ok, const std::string& what) {
    if (!ok) throw std::invalid_argument("tuner: " + what);
  };
  require(max_cycles >= 1, "cycles must be >= 1");
  require(std::isfinite(threshold) && threshold >= 0.0, "threshold must be finite and >= 0");
  const PolicyLineSearchSettings& p = policy;
  require(std::isfinite(p.alpha) && p.alpha >= 0.0 && p.alpha <= 1.0, "alpha must be in [0, 1]");
  require(p.initial_step > 0.0 && p.initial_step <= 1.0, "initial step must be in (0, 1]");
  require(p.step_growth >= 1.0 && std::isfinite(p.step_growth), "step growth must be >= 1");
  require(p.step_shrink > 0.0 && p.step_shrink < 1.0, "step shrink must be in (0, 1)");
  require(p.min_step > 0.0 && p.min_step < p.initial_step, "min step must be in (0, initial step)");
  require(p.explore_below > 0.0 && p.explore_below <= p.initial_step,
          "explore_below must be in (0, initial step]");
  require(probes.scale > 0.0 && probes.min_scale > 0.0 && probes.min_scale < probes.scale,
          "probe scales need 0 < min < initial");
  require(probes.growth >= 1.0 && std::isfinite(probes.growth), "probe growth must be >= 1");
  require(trust_region.radius > 0.0 && trust_region.min_radius > 0.0 &&
              trust_region.min_radius < trust_region.radius,
          "trust radii need 0 < min < initial");
  require(nlopt.first_step > 0.0 && nlopt.xtol > 0.0 && nlopt.xtol < nlopt.first_step,
          "refinement steps need 0 < xtol < first step");
  require(input_gain > 0.0 && std::isfinite(input_gain), "input gain w must be > 0");
  require(monitor_experiments >= 0, "monitor experiments must be >= 0");
  require(nlopt.restarts >= 0, "refine restarts must be >= 0");
  require(std::isfinite(descents.kd_factor) && descents.kd_factor >= 0.0,
          "second start Kd factor must be finite and >= 0");
  require(std::isfinite(descents.pi_factor) && descents.pi_factor > 0.0,
          "second start Kp/Ki factor must be finite and > 0");
  require(descents.count >= 1, "descents must be >= 1");
  require(model.proposals >= 0, "model proposals must be >= 0");
  require(std::isfinite(model.ms_margin) && model.ms_margin > 0.0 && model.ms_margin <= 1.0,
          "model Ms margin must be in (0, 1]");
  require(relearn_tolerance >= 0.0, "relearn tolerance must be >= 0");
  require(max_sensitivity == 0.0 || (std::isfinite(max_sensitivity) && max_sensitivity > 1.0),
          "max sensitivity must be 0 (off) or a finite value > 1");
  limits.validate();
  safety.validate();
  filter.validate();
  require(settle.experiments >= 0 && std::isfinite(settle.tolerance) && settle.tolerance >= 0.0,
          "settle needs experiments >= 0 and a finite tolerance >= 0");
  require(std::isfinite(verification.growth) && verification.growth > 1.0 &&
              std::isfinite(verification.max_window) && verification.max_window >= 1.0 &&
              verification.candidates >= 1,
          "verification needs growth > 1, max_window >= 1 and candidates >= 1");
  cost.target.rise_time > 0.0 && cost.target.settling_time > 0.0
      ? void()
      : throw std::invalid_argument("tuner: target times must be > 0");
}

std::string_view to_string(Phase phase) {
  switch (phase) {
    case Phase::learn:
      return "learn";
    case Phase::monitor:
      return "monitor";
    case Phase::relearn:
      return "relearn";
  }
  return "?";
}

std::string_view to_string(StopReason reason) {
  switch (reason) {
    case StopReason::none:
      return "";
    case StopReason::threshold:
      return "threshold";
    case StopReason::target:
      return "target";
    case StopReason::cycles:
      return "cycles";
    case StopReason::stalled:
      return "stalled";
    case StopReason::rule:
      return "rule";
    case StopReason::fit_failed:
      return "fit failed";
    case StopReason::settled:
      return "settled";
  }
  return "?";
}

std::string stop_text(const TuningResult& r) {
  std::string text(to_string(r.stop_reason));
  return r.stop_detail.empty() ? text : text + ": " + r.stop_detail;
}

namespace {

//! One learning episode: from its first trial (the initial gains, or the one that set off a
//! relearning: the plant changed) until a stop rule fires.
struct Episode {
  //! cycles: the learning cycles counted so far (a relearning starts its own count, a grown
  //! window goes on with the old one).
  Episode(const Trial& first, std::size_t first_response, int cycles, const TunerSettings& s,
          const Environment& env, const ExperimentSettings& experiment, const PolicySetup& policy,
          bool later_descents)
      : incumbent(first),
        samples{first.sample},
        best_merits{first.merit},
        plan(s, env.controller(), experiment, policy, incumbent, later_descents),
        first_response(first_response),
        best_response(first_response),
        cycles(cycles) {}

  //! Offers a trial to the evaluator and tells the strategy that proposed it; true when it is
  //! the best of all.
  bool offer(const Trial& trial, std::size_t response) {
    ++cycles;
    samples.push_back(trial.sample);
    const Incumbent::Verdict verdict = incumbent.offer(trial, running == Move::restart);
    plan.observe(trial, verdict.improved);
    best_merits.push_back(incumbent.global().merit);
    if (verdict.best_so_far) best_response = response;
    return verdict.best_so_far;
  }

  //! Done: the best improved by less than the tolerance, or than twice the noise in its J,
  //! over the last experiments, and the next proposal promises no more (StopReason::settled).
  bool settled(const SettleSettings& s, const Proposal& next) const {
    const auto n = static_cast<std::size_t>(s.experiments);
    if (n == 0 || best_merits.size() <= n) return false;
    const double now = best_merits.back(), then = best_merits[best_merits.size() - 1 - n];
    const double noise = 2.0 * incumbent.global().cost_std;  // differences within it are noise
    if (then - now > std::max(s.tolerance * std::abs(then), noise)) return false;
    return !(std::isfinite(next.predicted_cost) &&
             next.predicted_cost < now - std::max(s.tolerance * now, noise));
  }

  //! Threshold and target on the best, the plan's own stall, the budget (none: go on).
  StopReason stop_reason(const TunerSettings& s, double amplitude) const {
    const Trial& best = incumbent.best();
    if (!best.diverged && best.cost <= s.threshold) return StopReason::threshold;
    if (!best.diverged && s.stop_when_target_met && target_met(best.evaluation, s, amplitude))
      return StopReason::target;
    if (plan.stalled()) return StopReason::stalled;
    if (cycles >= s.max_cycles) return StopReason::cycles;
    return StopReason::none;
  }

  Incumbent incumbent;
  std::vector<LeastSquaresRefiner::Sample> samples;  // the residual model's data
  std::vector<double> best_merits;                   // the best of all's, after each trial
  TuningPlan plan;
  std::size_t first_response;  // in TuningResult::responses
  std::size_t best_response;   // the best of all's
  int cycles;                  // learning cycles, against max_cycles
  Move running = Move::hold;   // what proposed the candidate being run
};

CycleRecord record_of(int cycle, const Trial& t) {
  CycleRecord rec;
  rec.cycle = cycle;
  rec.gains = t.gains;
  rec.evaluation = t.evaluation;
  rec.diverged = t.diverged;
  rec.cost = t.cost;
  rec.cost_std = t.cost_std;
  rec.too_sensitive = t.too_sensitive;
  rec.over_overshoot_limit = t.over_overshoot_limit;
  rec.unsafe = t.unsafe;
  rec.aborted = t.aborted;
  rec.unsafe_reason = t.unsafe_reason;
  return rec;
}

void record_proposal(CycleRecord& rec, const Proposal& p) {
  rec.move = p.move;
  rec.step = p.step;
  rec.refiner = p.refiner;
  rec.identified_model = p.identified_model;
}

//! One experiment on the learning window (ending at `duration`), evaluated and judged against
//! the safety limits (resolved from the first, and from then on given to the environment,
//! which may abort at them).
Trial run_and_judge(Environment& env, const Evaluator& evaluator, const TunerSettings& s,
                    const PidGains& gains, double duration, TuningResult& result) {
  if (result.responses.empty()) env.set_abort_limits({});  // none before the first: a new run
  const StepResponse& response = result.responses.emplace_back(
      duration > env.settings().duration ? env.run_window(gains, duration) : env.run(gains));
  Trial trial = evaluator.evaluate(response, gains);
  if (result.responses.size() == 1) {
    result.safety =
        resolve_safety(s.safety, response, trial.evaluation, env.controller(), env.settings());
    env.set_abort_limits(result.safety);
  }
  Evaluator::judge_safety(trial, response, result.safety);
  result.unsafe_experiments += trial.unsafe ? 1 : 0;
  result.aborted_experiments += trial.aborted ? 1 : 0;
  return trial;
}

//! The learning window the best asks for: longer when it has not settled in this one (the
//! verification's test) and the verification is on, up to its cap; 0 when it has, or at the cap.
double grown_window(const TunerSettings& s, const Trial& best, double window, double cap) {
  const VerificationSettings& v = s.verification;
  if (!v.enabled || !v.grow_learning_window || best.diverged || window >= cap * (1.0 - 1e-9))
    return 0.0;
  if (settled_in_window(best.evaluation, window)) return 0.0;
  return std::min(cap, window * v.growth);
}

//! The guarded gains of the next proposal that the safety filter lets run (moved back where it
//! must), asking the plan again after each it refuses whole; nullopt when it refused
//! `refusals` in a row or the plan has no more. `next` ends as the last proposal.
std::optional<PidGains> filtered_candidate(Episode& episode, const History& history,
                                           std::optional<Proposal>& next, const Guard& guard,
                                           SafetyFilter* filter, const Evaluator& evaluator,
                                           const ExperimentSettings& learning,
                                           const TunerSettings& s, CycleRecord& rec) {
  for (;;) {
    const PidGains gains = guard.apply(*next);
    if (filter == nullptr) return gains;
    SafetyFilter::Outcome out = filter->filter(episode.incumbent.best().gains, gains, learning);
    if (!out.verdict.passed && rec.filtered.passed) rec.filtered = out.verdict;
    if (out.gains) {
      rec.filter_fraction = out.fraction;
      rec.filter_adjustment = out.adjustment;
      return out.gains;
    }
    ++rec.filter_refusals;  // the strategy is told, as if it had run and broken the constraint
    episode.plan.observe(evaluator.refused(gains, "filtered: " + out.verdict.text()), false);
    if (rec.filter_refusals >= s.filter.refusals || !(next = episode.plan.propose(history)))
      return std::nullopt;
  }
}

double overshoot_of(const Trial& t) {
  const double os = t.evaluation.standard.overshoot;
  return std::isfinite(os) ? os : 1e6;
}

}  // namespace

TuningResult tune(Environment& env, const Predictor& policy, LabelSpace labels,
                  const PidGains& initial, const TunerSettings& s, const CycleCallback& on_cycle) {
  s.validate();
  if (!policy) throw std::invalid_argument("tuner: no policy");
  const ExperimentSettings& es = env.settings();
  // The learning window: the case's, grown while the best at a stop has not settled in it.
  ExperimentSettings learning = es;
  const double max_window = (es.duration - es.t0) * s.verification.max_window;
  PolicySetup setup{policy, labels, {s.cost.target, es.duration - es.t0, es.amplitude}};
  const Evaluator evaluator(env, s);
  const Guard guard(s.limits, s.omega_theta, s.input_gain);
  std::optional<SafetyFilter> filter;
  if (s.filter.enabled) filter.emplace(s, env.controller(), es);
  const auto new_episode = [&](const Trial& first, std::size_t at, int cycles) {
    return std::make_unique<Episode>(first, at, cycles, s, env, learning, setup,
                                     initial.kd > 0.0);
  };
  TuningResult result;
  result.initial_gains = initial;
  std::unique_ptr<Episode> episode;  // while learning
  Trial committed;                   // the last episode's best, run while monitoring
  std::size_t committed_response = 0;
  PidGains candidate = initial;
  double grow_to = 0.0;  // > 0: the next experiment runs the best on a window grown to this
  StopReason grow_reason = StopReason::none;  // the stop that grew it
  double window_before = 0.0;                 // and the window it grew from (its duration)
  int monitored = 0;
  for (int cycle = 0; cycle < s.max_cycles + s.monitor_experiments; ++cycle) {
    const bool grown = grow_to > 0.0;
    if (grown) window_before = learning.duration, learning.duration = learning.t0 + grow_to, grow_to = 0.0;
    const Trial trial =
        run_and_judge(env, evaluator, s, candidate, learning.duration, result);  // run, evaluate
    CycleRecord rec = record_of(cycle, trial);
    const StepResponse& response = result.responses.back();
    // An environment whose window cannot grow ran its own: learning stays on it.
    learning.duration = std::min(learning.duration, response.duration);
    rec.window = learning.duration - learning.t0, rec.window_grown = grown;
    const bool learning_cycle = cycle == 0 || episode;
    if (learning_cycle) {
      ++result.cycles;
      result.max_overshoot_during_learning =
          std::max(result.max_overshoot_during_learning, overshoot_of(trial));
    } else {
      ++monitored;
    }
    if (cycle == 0) result.initial = trial.evaluation, result.initial_cost = trial.cost;
    if (cycle == 0) {
      episode = new_episode(trial, 0, 1), rec.accepted = true;
    } else if (grown && episode && trial.unsafe) {
      // The best breaks a constraint on the longer window: learning stops where it stopped,
      // on its window, with the best it had (the verification will not pass it either).
      learning.duration = window_before;
      episode->incumbent.return_to_global();
      committed = episode->incumbent.global();
      committed_response = episode->best_response;
      episode.reset();
      result.stop_reason = grow_reason;
      result.converged = false;
      result.stop_detail = "on the window grown to " + shown_number(rec.window, 4) +
                           " s the best broke a constraint: " + trial.unsafe_reason;
    } else if (grown && episode) {
      // The best on the longer window starts learning again there: every strategy's memory
      // (the model's fits, the residual samples, the simplex, the merits) holds costs of the
      // old window, which are not compared with the new.
      ++result.window_growths;
      setup.context.window = rec.window;
      episode = new_episode(trial, result.responses.size() - 1, episode->cycles + 1);
      rec.accepted = true;
    } else if (episode) {
      rec.accepted = episode->offer(trial, result.responses.size() - 1);  // offer, observe
    } else if (trial.cost > std::max(s.threshold, committed.cost) * (1.0 + s.relearn_tolerance)) {
      // The committed gains have degraded: the plant changed, learn again from them.
      ++result.relearn_events;
      if (filter) filter->reset();
      episode = new_episode(trial, result.responses.size() - 1, 0), rec.accepted = true;
    }
    if (filter && episode) filter->observe(response, trial.gains, !trial.unsafe, result.safety);
    rec.phase = !episode                    ? Phase::monitor
                : result.relearn_events > 0 ? Phase::relearn
                                            : Phase::learn;
    if (episode) {
      rec.best_cost = episode->incumbent.global().cost;
      const History history{
          episode->incumbent, episode->samples,
          std::span<const StepResponse>(result.responses).subspan(episode->first_response), trial,
          rec.accepted};
      StopReason reason = episode->stop_reason(s, es.amplitude);  // stop?
      std::optional<Proposal> next;
      std::optional<PidGains> gains;
      if (reason == StopReason::none && !(next = episode->plan.propose(history)))  // propose
        reason = StopReason::stalled;
      if (reason == StopReason::none &&  // guard and filter
          !(gains = filtered_candidate(*episode, history, next, guard, filter ? &*filter : nullptr,
                                       evaluator, learning, s, rec))) {
        reason = StopReason::stalled;
        result.stop_detail = "the safety filter refused " + std::to_string(rec.filter_refusals) +
                             " proposals in a row, the last: " + rec.filtered.text();
      }
      result.refused_proposals += rec.filter_refusals;
      result.filtered_candidates += rec.filtered.passed ? 0 : 1;
      if (reason == StopReason::none && episode->settled(s.settle, *next))
        reason = StopReason::settled;
      // Done, but the best has not settled in its window: learning must see the tail too.
      if (reason != StopReason::none && reason != StopReason::cycles)
        grow_to = grown_window(s, episode->incumbent.global(), rec.window, max_window),
        grow_reason = reason;
      // Not a best the identified model calls unstable: on a longer window it would diverge.
      if (grow_to > 0.0 && filter && filter->unstable_on_fit(episode->incumbent.global().gains)) {
        grow_to = 0.0;
        result.stop_detail = "the best has not settled and the identified model calls it "
                             "unstable: not run on a longer window";
      }
      if (grow_to > 0.0) {
        result.stop_detail.clear();  // learning goes on: not why it stopped
        rec.move = Move::grow;
        candidate = episode->incumbent.global().gains;
        episode->running = Move::grow;
      } else if (reason == StopReason::none) {
        record_proposal(rec, *next);
        rec.predicted = setup.predict(episode->incumbent.best());
        candidate = *gains;
        episode->running = next->move;
      } else {
        episode->incumbent.return_to_global();
        committed = episode->incumbent.global();
        committed_response = episode->best_response;
        episode.reset();
        result.stop_reason = reason;
        result.converged = reason == StopReason::threshold || reason == StopReason::target;
      }
    } else {
      rec.best_cost = committed.cost;
    }
    if (!episode) candidate = committed.gains, rec.move = Move::hold;
    rec.next = candidate;
    result.history.push_back(rec);
    if (on_cycle) on_cycle(result.history.back());
    if (!episode && (s.monitor_experiments == 0 || monitored >= s.monitor_experiments)) break;
  }
  result.experiments = static_cast<int>(result.history.size());
  if (filter) result.filter_predictions = filter->predictions();
  result.window = learning.duration - learning.t0;
  const std::size_t best_record = episode ? episode->best_response : committed_response;
  take_best(result, best_record, env, s);
  // Not on a plant: a best the identified model calls unstable would diverge on the long window,
  // unless the plant itself refuted the model there.
  const bool refuted = best_record < result.responses.size() &&
                       filter && filter->refuted_at(result.best_gains, result.responses[best_record], learning);
  if (s.verification.enabled && filter && filter->unstable_on_fit(result.best_gains) && !refuted) {
    result.verification.ran = true;
    result.verification.gains = result.best_gains;
    result.verification.reason = "not run: the identified model calls the loop unstable";
    result.verification.margins_why_none = result.verification.reason;
  } else if (s.verification.enabled) {
    verify_result(env, result, s);
  }
  return result;
}

bool accomplished(const TuningResult& r) {
  if (!r.verification.verified) return false;
  if (r.stop_reason == StopReason::rule) return true;
  return r.converged && (r.stop_reason != StopReason::target || r.verification.target_met);
}

}  // namespace uslc
