#include "uslc/tuning/tuner.hpp"

#include "uslc/tuning/ask_tell.hpp"
#include "uslc/tuning/least_squares_refiner.hpp"
#include "uslc/tuning/model_proposal.hpp"
#include "uslc/plant/identification.hpp"

#include <algorithm>
#include <cmath>
#include <memory>
#include <stdexcept>
#include <string>

namespace uslc {
namespace {

//! The indicators the cost sees, in the paper's shape.
PaperIndicators cost_indicators(const StepEvaluation& e, IndicatorSet set) {
  if (set == IndicatorSet::paper) return e.paper;
  const auto time = [](double t) { return std::isfinite(t) ? std::optional<double>(t) : std::nullopt; };
  return {e.standard.overshoot / 100.0, e.paper.error, time(e.standard.rise_time),
          time(e.standard.settling_time)};
}

//! How the responses of this environment are read for the sensitivity estimate.
std::optional<SensitivityOptions> sensitivity_options(const Environment& env, const TunerSettings& s) {
  if (s.max_sensitivity == 0.0) return std::nullopt;
  SensitivityOptions o;
  const PidSettings& pid = env.controller();
  o.time = env.settings().mode == ControllerMode::discrete ? SensitivityTime::discrete
                                                           : SensitivityTime::continuous;
  o.u_min = std::max(pid.u_min, env.settings().actuator_min);
  o.u_max = std::min(pid.u_max, env.settings().actuator_max);
  o.setpoint_weight_p = pid.setpoint_weight_p;
  o.setpoint_weight_d = pid.setpoint_weight_d;
  return o;
}

//! How far the response's estimated Ms exceeds the limit (0: within it, or no estimate): a
//! reliable estimate, a lower bound (peak above the band), an unsettled window continued by its
//! tail's modes (as accurate, docs/SENSITIVITY.md), or else an unsettled window's approximation
//! with y held: less its tail deviation if the tail creeps (such a loop is overstated by about
//! that much), at least its tail deviation above the limit if it rings.
double sensitivity_excess(const StepEvaluation& e, const TunerSettings& s) {
  if (s.max_sensitivity == 0.0 || !e.sensitivity) return 0.0;
  const SensitivityEstimate& m = *e.sensitivity;
  const bool unsettled = m.issue == SensitivityIssue::not_settled && !m.tail_extrapolated;
  const double margin = unsettled && m.tail_creeping ? m.tail_deviation : 0.0;
  // 1 %: the estimator's accuracy against the model (docs/SENSITIVITY.md), so that the true Ms
  // of an accepted loop stays within the limit.
  const double excess =
      std::isfinite(m.peak) ? std::max(0.0, 1.01 * m.peak - margin - s.max_sensitivity) : 0.0;
  // Held and still ringing at the window's end: that approximation can be low (1.83 for a loop
  // of ah-resonant-w1 with Ms 2.04), so the loop counts as too lightly damped.
  const double ringing = unsettled && !m.tail_creeping ? excess + m.tail_deviation : excess;
  // Behind every loop that decays; among such loops, the held approximation still ranks them.
  return m.tail_growing ? 1e3 + ringing : ringing;
}

//! What the evaluator ranks: the cost of a robust candidate; behind every robust one (whose cost
//! stays below kTooSensitive), a too sensitive one ranked by its excess.
constexpr double kTooSensitive = 1e3;
double merit(double cost, double excess) { return excess > 0.0 ? kTooSensitive * (1.0 + excess) : cost; }

StepEvaluation evaluate(const StepResponse& r, const TunerSettings& s,
                        const std::optional<SensitivityOptions>& sensitivity,
                        const PidGains& gains) {
  EvaluationOptions options;
  options.cost = s.cost;
  options.sensitivity = sensitivity;
  if (options.sensitivity) options.sensitivity->gains = gains;  // for setpoint weights != 1
  StepEvaluation e = evaluate_response(
      {r.t, r.y, r.u, r.t0, r.amplitude, r.duration, r.diverged}, options);
  e.cost = tuning_cost(e, s, r.duration - r.t0, r.amplitude);
  return e;
}

//! The candidate a fraction `step` of the way from the best gains to the predicted K*.
PidGains move(const PidGains& best, const std::array<double, 3>& d, double step, LabelSpace labels,
              double alpha) {
  PidGains out = best;
  double* k[3] = {&out.kp, &out.ki, &out.kd};
  const double b[3] = {best.kp, best.ki, best.kd};
  for (int i = 0; i < 3; ++i) {
    if (labels == LabelSpace::log_gain) {
      *k[i] = b[i] > 0.0 ? b[i] * std::exp(step * d[i]) : b[i];
    } else {
      const double target = d[i] + alpha * b[i];  // K* = d + alpha K
      *k[i] = b[i] + step * (target - b[i]);
    }
  }
  return out;
}

using Sample = LeastSquaresRefiner::Sample;

//! ln K of gains (a gain that is not positive stays 0: fixed, never used).
std::array<double, 3> log_gains(const PidGains& g) {
  const double k[3] = {g.kp, g.ki, g.kd};
  std::array<double, 3> x{};
  for (std::size_t i = 0; i < 3; ++i) x[i] = k[i] > 0.0 ? std::log(k[i]) : 0.0;
  return x;
}

//! A response the residual model may use: finite indicators and both times reached. Past the
//! cliff where a time is not reached (it counts as the window) the residuals jump; those
//! experiments would spoil a linear fit, and the trust region learns of the cliff by failing.
bool smooth(const StepEvaluation& e, const TunerSettings& s) {
  const PaperIndicators p = cost_indicators(e, s.indicators);
  return std::isfinite(p.overshoot) && std::isfinite(p.error) && p.rise_time && p.settling_time;
}

//! What follows the policy's failed line search: one point (ln K) per cycle, told its outcome.
class Refiner {
 public:
  virtual ~Refiner() = default;
  //! The next point; false once converged.
  virtual bool ask(std::array<double, 3>& x) = 0;
  //! The last point's merit, its sample (as run) and whether it became the best.
  virtual void tell(double merit, const Sample& evaluated, bool improved) = 0;
  //! As in CycleRecord::refiner.
  virtual const char* name() const = 0;
};

//! NLopt's Nelder–Mead or BOBYQA on the merit. Its first point is the best itself, whose merit
//! is known: it is told without an experiment.
class NloptRefiner final : public Refiner {
 public:
  NloptRefiner(AskTellOptimiser::Algorithm algorithm, const std::array<double, 3>& x0,
               const std::array<double, 3>& lo, const std::array<double, 3>& hi, double step,
               double xtol, double best_merit)
      : optimiser_(algorithm, x0, lo, hi, step, xtol),
        name_(algorithm == AskTellOptimiser::Algorithm::bobyqa ? "bobyqa" : "nelder-mead") {
    std::array<double, 3> first{};
    if (optimiser_.ask(first) && first == x0) optimiser_.tell(best_merit);
  }
  bool ask(std::array<double, 3>& x) override { return optimiser_.ask(x); }
  void tell(double merit, const Sample&, bool) override { optimiser_.tell(merit); }
  const char* name() const override { return name_; }

 private:
  AskTellOptimiser optimiser_;
  const char* name_;
};

//! The Gauss–Newton trust region on the residuals, fitted to every experiment of the run.
class ResidualRefiner final : public Refiner {
 public:
  ResidualRefiner(const std::array<double, 3>& lo, const std::array<double, 3>& hi, double radius,
                  double min_radius, double max_step, const Sample& best,
                  const std::vector<Sample>& samples)
      : refiner_(lo, hi, radius, min_radius, max_step), best_(best), samples_(samples) {}
  bool ask(std::array<double, 3>& x) override { return refiner_.ask(best_, samples_, x); }
  void tell(double, const Sample& evaluated, bool improved) override {
    refiner_.tell(evaluated, improved);
    if (improved) best_ = evaluated;
  }
  const char* name() const override { return "least-squares"; }

 private:
  LeastSquaresRefiner refiner_;
  Sample best_;
  const std::vector<Sample>& samples_;
};

//! A refinement over ln K from the best gains, in a box of two decades around them inside the
//! bounds (a gain that is not positive stays fixed), first step or trust radius explore_scale
//! times 2^restart.
std::unique_ptr<Refiner> start_refinement(const PidGains& gains, const Sample& best,
                                          double best_merit, int restart, const TunerSettings& s,
                                          const std::vector<Sample>& samples) {
  const double step = s.explore_scale * std::pow(2.0, restart);
  const double b[3] = {gains.kp, gains.ki, gains.kd};
  const double lo_bound[3] = {s.limits.min.kp, s.limits.min.ki, s.limits.min.kd};
  const double hi_bound[3] = {s.limits.max.kp, s.limits.max.ki, s.limits.max.kd};
  const std::array<double, 3>& x0 = best.x;
  std::array<double, 3> lo = x0, hi = x0;
  for (std::size_t i = 0; i < 3; ++i) {
    if (!(b[i] > 0.0)) continue;  // fixed at 0 in ln space, never used
    lo[i] = std::min(x0[i], std::max(x0[i] - std::log(100.0),
                                     lo_bound[i] > 0.0 ? std::log(lo_bound[i]) : -1e300));
    hi[i] = std::max(x0[i], std::min(x0[i] + std::log(100.0), std::log(hi_bound[i])));
  }
  // The residual model serves J only: while the best is too sensitive (ranked by its excess,
  // not by J) and for the restarts, which look for another basin, Nelder–Mead on the merit.
  const bool residual_model = s.refinement == TunerSettings::Refinement::least_squares &&
                              best_merit < kTooSensitive && restart == 0;
  switch (residual_model ? s.refinement : s.refinement == TunerSettings::Refinement::bobyqa
                                              ? TunerSettings::Refinement::bobyqa
                                              : TunerSettings::Refinement::nelder_mead) {
    case TunerSettings::Refinement::least_squares:
      return std::make_unique<ResidualRefiner>(lo, hi, step, s.min_explore_scale,
                                               std::log(s.limits.max_change_factor), best, samples);
    case TunerSettings::Refinement::bobyqa:
      return std::make_unique<NloptRefiner>(AskTellOptimiser::Algorithm::bobyqa, x0, lo, hi, step,
                                            s.min_explore_scale, best_merit);
    default:
      return std::make_unique<NloptRefiner>(AskTellOptimiser::Algorithm::nelder_mead, x0, lo, hi,
                                            step, s.min_explore_scale, best_merit);
  }
}

struct ModelMove {
  PidGains gains;
  IdentifiedModel fit;
};

//! The gains a model of the episode's responses proposes, searched around centre; nullopt if
//! there are none (no usable response, no fit, no robust point on the model).
std::optional<ModelMove> model_proposal(const Environment& env, const TunerSettings& s,
                                       std::span<const StepResponse> earlier,
                                       const StepResponse& latest, const PidGains& centre,
                                       const std::optional<MeasuredResiduals>& measured,
                                       const std::optional<PidGains>& warm_start,
                                       const std::optional<IdentifiedModel>& last_fit) {
  const ExperimentSettings& es = env.settings();
  std::vector<const StepResponse*> responses;
  for (const StepResponse& r : earlier) responses.push_back(&r);
  responses.push_back(&latest);
  IdentificationOptions io;
  // The plant's time scale is unknown: the window's fifteenth (the rule of the cases) only
  // scales the fit's grid, which spans more than two decades each way.
  io.time_scale = (es.duration - es.t0) / 15.0;
  io.held_input = es.mode == ControllerMode::discrete;
  if (last_fit) io.warm_start = &*last_fit;
  const std::optional<IdentifiedModel> fit = identify_model(responses, io);
  if (!fit) return std::nullopt;
  const double ms_limit = s.model_ms_margin * (s.max_sensitivity > 0.0 ? s.max_sensitivity : 2.0);
  const std::optional<ModelProposal> p =
      propose_from_model(fit->model, env.controller(), es, s, centre, ms_limit, io.time_scale,
                         // The correction is local: for the proposals that follow the first.
                         warm_start ? measured : std::nullopt, warm_start);
  if (!p) return std::nullopt;
  return ModelMove{p->gains, *fit};
}

//! True when some gain of b differs from a's by more than the fraction tolerance.
bool gains_differ(const PidGains& a, const PidGains& b, double tolerance) {
  const auto differ = [&](double x, double y) {
    return x != y && !(x > 0.0 && y > 0.0 && std::abs(std::log(x / y)) <= tolerance);
  };
  return differ(a.kp, b.kp) || differ(a.ki, b.ki) || differ(a.kd, b.kd);
}

}  // namespace

void TunerSettings::validate() const {
  auto require = [](bool ok, const std::string& what) {
    if (!ok) throw std::invalid_argument("tuner: " + what);
  };
  require(max_cycles >= 1, "cycles must be >= 1");
  require(std::isfinite(threshold) && threshold >= 0.0, "threshold must be finite and >= 0");
  require(std::isfinite(alpha) && alpha >= 0.0 && alpha <= 1.0, "alpha must be in [0, 1]");
  require(initial_step > 0.0 && initial_step <= 1.0, "initial step must be in (0, 1]");
  require(step_growth >= 1.0 && std::isfinite(step_growth), "step growth must be >= 1");
  require(step_shrink > 0.0 && step_shrink < 1.0, "step shrink must be in (0, 1)");
  require(min_step > 0.0 && min_step < initial_step, "min step must be in (0, initial step)");
  require(explore_below > 0.0 && explore_below <= initial_step, "explore_below must be in (0, initial step]");
  require(explore_scale > 0.0 && min_explore_scale > 0.0 && min_explore_scale < explore_scale,
          "explore scales need 0 < min < initial");
  require(input_gain > 0.0 && std::isfinite(input_gain), "input gain w must be > 0");
  require(monitor_experiments >= 0, "monitor experiments must be >= 0");
  require(refine_restarts >= 0, "refine restarts must be >= 0");
  require(std::isfinite(second_start_kd_factor) && second_start_kd_factor >= 0.0,
          "second start Kd factor must be finite and >= 0");
  require(std::isfinite(second_start_pi_factor) && second_start_pi_factor > 0.0,
          "second start Kp/Ki factor must be finite and > 0");
  require(descents >= 1, "descents must be >= 1");
  require(model_proposals >= 0, "model proposals must be >= 0");
  require(std::isfinite(model_ms_margin) && model_ms_margin > 0.0 && model_ms_margin <= 1.0,
          "model Ms margin must be in (0, 1]");
  require(relearn_tolerance >= 0.0, "relearn tolerance must be >= 0");
  require(max_sensitivity == 0.0 || (std::isfinite(max_sensitivity) && max_sensitivity > 1.0),
          "max sensitivity must be 0 (off) or a finite value > 1");
  limits.validate();
  cost.target.rise_time > 0.0 && cost.target.settling_time > 0.0
      ? void()
      : throw std::invalid_argument("tuner: target times must be > 0");
}

namespace {
CostOptions cost_options(const TunerSettings& s, double window, double amplitude) {
  CostOptions options = s.cost;
  options.window = window;
  options.amplitude = amplitude;
  return options;
}
}  // namespace

double tuning_cost(const StepEvaluation& e, const TunerSettings& s, double window,
                   double amplitude) {
  return paper_cost(cost_indicators(e, s.indicators), cost_options(s, window, amplitude));
}

std::array<double, 4> tuning_residuals(const StepEvaluation& e, const TunerSettings& s,
                                       double window, double amplitude) {
  return paper_cost_residuals(cost_indicators(e, s.indicators), cost_options(s, window, amplitude));
}

bool target_met(const StepEvaluation& e, const TunerSettings& s, double amplitude) {
  const PaperIndicators p = cost_indicators(e, s.indicators);
  const PaperTarget& t = s.cost.target;
  return std::isfinite(p.overshoot) && p.overshoot <= t.overshoot &&
         std::abs(p.error / amplitude) <= std::abs(t.error) && p.rise_time &&
         *p.rise_time <= t.rise_time && p.settling_time && *p.settling_time <= t.settling_time;
}

TuningResult tune(Environment& env, const Predictor& policy, LabelSpace labels,
                  const PidGains& initial, const TunerSettings& s, const CycleCallback& on_cycle) {
  s.validate();
  if (!policy) throw std::invalid_argument("tuner: no policy");
  const ExperimentSettings& es = env.settings();
  FeatureContext context{s.cost.target, es.duration - es.t0, es.amplitude};
  const std::optional<SensitivityOptions> sensitivity = sensitivity_options(env, s);
  TuningResult result;
  result.initial_gains = initial;

  PidGains candidate = initial;
  PidGains best_gains = initial;
  StepEvaluation best_eval;
  bool best_diverged = false;
  double best_cost = 0.0;
  double best_merit = 0.0;  // what the evaluator compares (merit)
  double step = s.initial_step;
  bool exploring = false;            // probing single gains after the policy's line search failed
  double scale = s.explore_scale;    // ln of the probing factor
  int move_index = 0;                // 0..5: gain move_index / 2, up if even, down if odd
  int good_move = 0;                 // the probe that last improved: tried first next time
  int failed_probes = 0;             // since the last improvement or scale change
  bool policy_on_trial = false;      // the policy gets one try after probes improved
  // The policy is asked again after this many improving probes: doubled after each failed
  // trial (its direction keeps failing on this plant), back to 1 once it succeeds.
  int policy_interval = 1, probe_wins = 0;
  std::unique_ptr<Refiner> refiner;           // set while refining
  std::vector<Sample> samples;                // every learning experiment: the residual model's data
  Sample best_sample{};
  std::array<double, 3> refine_point{};       // its next point, ln K
  int restarts = 0;
  // The later descents (TunerSettings::descents). While one runs (second), best_* describe its
  // own best and global_* the best of all experiments.
  enum class Descent { first, start_next, second, done } descent = Descent::first;
  int descents_started = 1;
  PidGains global_gains = initial;
  StepEvaluation global_eval;
  double global_cost = 0.0, global_merit = 0.0;
  bool global_diverged = false;
  Sample global_sample{};
  const bool second_start = s.second_start_kd_factor > 0.0 && s.second_start_kd_factor != 1.0 &&
                            initial.kd > 0.0;
  const auto return_to_global_best = [&] {
    best_gains = global_gains, best_eval = global_eval, best_cost = global_cost;
    best_merit = global_merit, best_diverged = global_diverged, best_sample = global_sample;
  };
  // Model proposals (TunerSettings::model_proposals): the episode's responses start at
  // result.responses[episode_start]; model_move: the candidate is one, and model_clipped: the
  // change limit held it short of the model's gains. Then the next proposal goes on from it,
  // accepted or not (each experiment still within the change limit of the one before).
  bool modelling = s.model_proposals > 0, model_move = false, model_clipped = false;
  int model_moves = 0, model_rejections = 0;
  std::optional<PidGains> model_target;  // the last proposal's gains before the change limit
  std::optional<IdentifiedModel> model_fit;  // and its model
  std::size_t episode_start = 0;
  bool learning = true;
  int learn_cycles = 0, episode_cycles = 0, monitored = 0;
  std::array<double, kFeatureCount> features{};
  std::array<double, 3> prediction{};

  const int total = s.max_cycles + s.monitor_experiments;
  for (int cycle = 0; cycle < total; ++cycle) {
    StepResponse response = env.run(candidate);
    CycleRecord rec;
    rec.cycle = cycle;
    rec.gains = candidate;
    rec.diverged = response.diverged;
    rec.evaluation = evaluate(response, s, sensitivity, candidate);
    const double excess = response.diverged ? 0.0 : sensitivity_excess(rec.evaluation, s);
    rec.too_sensitive = excess > 0.0;
    rec.cost = rec.evaluation.cost;
    const double rec_merit = merit(rec.cost, excess);
    const Sample sample{log_gains(candidate),
                        tuning_residuals(rec.evaluation, s, response.duration - response.t0,
                                         response.amplitude),
                        !response.diverged && smooth(rec.evaluation, s)};
    if (learning) samples.push_back(sample);
    rec.phase = learning ? (result.relearn_events > 0 ? "relearn" : "learn") : "monitor";
    if (learning) {
      result.max_overshoot_during_learning =
          std::max(result.max_overshoot_during_learning,
                   std::isfinite(rec.evaluation.standard.overshoot) ? rec.evaluation.standard.overshoot
                                                                    : 1e6);
    }

    if (cycle == 0) {
      result.initial = rec.evaluation;
      result.initial_cost = rec.cost;
    }
    const bool first = cycle == 0;
    if (!learning) {
      // Monitoring the committed gains: learn again from them if the cost has degraded.
      ++monitored;
      const double limit = std::max(s.threshold, best_cost) * (1.0 + s.relearn_tolerance);
      if (rec.cost > limit) {
        learning = true;
        ++result.relearn_events;
        rec.phase = "relearn";
        rec.accepted = true;  // the plant changed: the old best no longer describes it
        best_eval = rec.evaluation;
        best_cost = rec.cost;
        best_merit = rec_merit;
        best_diverged = rec.diverged;
        best_sample = sample;
        samples.assign(1, sample);  // the old plant's experiments no longer describe it
        global_gains = candidate, global_eval = best_eval, global_cost = best_cost;
        global_merit = best_merit, global_diverged = best_diverged, global_sample = sample;
        descent = Descent::first;
        descents_started = 1;
        step = s.initial_step;
        exploring = policy_on_trial = false;
        refiner.reset();
        scale = s.explore_scale;
        good_move = failed_probes = probe_wins = 0;
        policy_interval = 1;
        episode_cycles = 0;
        modelling = s.model_proposals > 0;
        model_moves = model_rejections = 0;
        model_target.reset();
        model_fit.reset();
        episode_start = result.responses.size();  // this response is the episode's first
      }
    } else {
      ++learn_cycles;
      ++episode_cycles;
      const bool descent_start = descent == Descent::start_next;
      if (descent_start) {
        // A diverged start ends the second descent at once: back to the best of the first.
        descent = rec.diverged ? Descent::done : Descent::second;
        step = s.initial_step;
        exploring = policy_on_trial = false;
        scale = s.explore_scale;
        good_move = failed_probes = probe_wins = 0;
        policy_interval = 1;
        restarts = 0;
      }
      rec.accepted = first || (!rec.diverged && (descent_start || rec_merit < best_merit));
      if (rec.accepted) best_merit = rec_merit, best_sample = sample;
      if (model_move) {
        // The evaluator alone judges a model proposal; the policy's step is left as it was.
        if (rec.accepted) {
          best_gains = candidate;
          best_eval = rec.evaluation;
          best_cost = rec.cost;
          best_diverged = rec.diverged;
          model_rejections = 0;
        } else {
          // Its response was near where the model was wrong: fitted again with it, the model
          // gets another try; the third rejected target in a row ends the proposals. A clipped
          // one is a step on the way.
          if (!model_clipped) ++model_rejections;
          modelling = !rec.diverged && !rec.too_sensitive && model_rejections <= 2;
        }
      } else if (refiner) {
        refiner->tell(rec_merit, sample, rec.accepted);
        if (rec.accepted) {
          best_gains = candidate;
          best_eval = rec.evaluation;
          best_cost = rec.cost;
          best_diverged = rec.diverged;
        }
      } else if (rec.accepted) {
        best_gains = candidate;
        best_eval = rec.evaluation;
        best_cost = rec.cost;
        best_diverged = rec.diverged;
        if (exploring) {
          // A probe improved: the same probe comes first again, a little bolder (a pattern
          // move); every policy_interval such wins the policy gets one try from the new best.
          good_move = move_index;
          failed_probes = 0;
          scale = std::min(scale * s.step_growth, s.explore_scale);
          if (++probe_wins >= policy_interval) {
            exploring = false;
            policy_on_trial = true;
            probe_wins = 0;
            step = s.initial_step;
          }
        } else if (!first) {
          policy_on_trial = false;
          policy_interval = 1;
          step = std::min(1.0, step * s.step_growth);
        }
      } else if (exploring) {
        // Next probe; right after a win its reverse only goes back to a worse point: skip it.
        move_index = (move_index + 1) % 6;
        if (failed_probes == 0 && move_index == (good_move ^ 1)) move_index = (move_index + 1) % 6;
        if (++failed_probes >= 5) failed_probes = 0, scale *= 0.5;
      } else {
        step *= s.step_shrink;
        if (s.explore && s.refinement != TunerSettings::Refinement::probes &&
            step < s.explore_below) {
          restarts = 0;
          refiner = start_refinement(best_gains, best_sample, best_merit, 0, s, samples);
        } else if (s.explore && (policy_on_trial || step < s.explore_below)) {
          exploring = true;
          // After a failed trial the probe that last improved comes first (a pattern move).
          if (policy_on_trial) policy_interval = std::min(2 * policy_interval, 8);
          move_index = good_move;
          policy_on_trial = false;
        }
      }
    }
    if (learning && rec.accepted && (first || best_merit < global_merit)) {
      global_gains = best_gains, global_eval = best_eval, global_cost = best_cost;
      global_merit = best_merit, global_diverged = best_diverged, global_sample = best_sample;
    }
    rec.accepted = rec.accepted && best_merit <= global_merit;
    rec.best_cost = global_cost;

    // Stop tests on the best so far; max_cycles bounds each learning episode.
    if (learning) {
      std::string reason;
      if (!best_diverged && best_cost <= s.threshold) reason = "threshold";
      else if (!best_diverged && s.stop_when_target_met && target_met(best_eval, s, es.amplitude))
        reason = "target";
      else if (!refiner && (exploring ? scale < s.min_explore_scale : step < s.min_step))
        reason = "stalled";
      else if (episode_cycles >= s.max_cycles) reason = "cycles";
      else if (refiner) {
        // Converged: start again from the best with a bolder step, a few times.
        while (!refiner->ask(refine_point)) {
          if (restarts == 0 && second_start && descent != Descent::done && descents_started < s.descents) {
            // From this descent's own best: the best so far if it won, else further out (more D
            // again) rather than the same start again from the best so far.
            descent = Descent::start_next;
            ++descents_started;
            refiner.reset();
            break;
          }
          if (restarts == 0 && descent == Descent::second) {
            descent = Descent::done;  // the restarts go on from the better descent
            return_to_global_best();
          }
          if (restarts == s.refine_restarts) {
            reason = "stalled";
            break;
          }
          ++restarts;
          refiner = start_refinement(best_gains, best_sample, best_merit, restarts, s, samples);
        }
      }
      if (!reason.empty()) {
        refiner.reset();
        return_to_global_best();
        result.stop_reason = reason;
        result.converged = reason == "threshold" || reason == "target";
        learning = false;
      }
    }

    if (learning) {
      compute_features(best_eval, best_diverged, best_gains, context, features);
      policy(features, prediction);
      rec.predicted = prediction;
      PidGains proposal = best_gains;
      // A model proposal goes on from the last one while the change limit held it short.
      const bool on_the_way = model_move && model_clipped;
      const PidGains model_base = on_the_way ? candidate : best_gains;
      // Where the model's error is measured: the latest experiment (where the model was last
      // tried, accepted or not), else the best, if its response reached both times.
      const auto correction_point = [&]() -> std::optional<MeasuredResiduals> {
        if (sample.smooth) return MeasuredResiduals{candidate, sample.r};
        if (best_sample.smooth) return MeasuredResiduals{best_gains, best_sample.r};
        return std::nullopt;
      };
      model_move = false;
      if (modelling && !refiner && !exploring && descent == Descent::first) {
        std::optional<ModelMove> from_model;
        if (model_moves < s.model_proposals)
          from_model = model_proposal(
              env, s,
              std::span<const StepResponse>(result.responses).subspan(episode_start),
              response, model_base, correction_point(), model_target, model_fit);
        // One that would not move the gains ends the proposals: the model has nothing to add;
        // so does one after a rejected target (not a step on the way) that would run it again.
        model_move = from_model && gains_differ(model_base, from_model->gains, 1e-3) &&
                     !(!rec.accepted && !on_the_way && model_target &&
                       !gains_differ(*model_target, from_model->gains, 1e-3));
        if (model_move) {
          model_target = from_model->gains;
          model_fit = from_model->fit;
          proposal = from_model->gains;
          rec.identified_model = from_model->fit.model.to_string();
        }
        modelling = model_move;
      }
      if (model_move) {
        ++model_moves;
      } else if (descent == Descent::start_next) {
        proposal.kd *= s.second_start_kd_factor;
        proposal.kp *= s.second_start_pi_factor;
        proposal.ki *= s.second_start_pi_factor;
      } else if (refiner) {
        double* gain[3] = {&proposal.kp, &proposal.ki, &proposal.kd};
        for (int i = 0; i < 3; ++i)
          if (*gain[i] > 0.0) *gain[i] = std::exp(refine_point[static_cast<std::size_t>(i)]);
      } else if (exploring) {
        // The policy's direction failed at small steps: probe one gain at a time.
        double* gain[3] = {&proposal.kp, &proposal.ki, &proposal.kd};
        *gain[move_index / 2] *= std::exp(move_index % 2 ? -scale : scale);
      } else {
        proposal = move(best_gains, prediction, step, labels, s.alpha);
      }
      const PidGains& from = model_move ? model_base : best_gains;
      const PidGains target = proposal;
      proposal = limit_gains(from, proposal, s.limits);
      if (s.omega_theta)
        proposal = project_into_omega_theta(from, proposal, *s.omega_theta, s.input_gain);
      model_clipped = model_move && gains_differ(proposal, target, 1e-9);
      const bool restart = descent == Descent::start_next;
      rec.step = restart || refiner || model_move ? 0.0 : exploring ? scale : step;
      rec.move = model_move ? "model"
                 : restart  ? "restart"
                 : refiner  ? "refine"
                 : exploring ? "explore"
                             : "policy";
      if (refiner) rec.refiner = refiner->name();
      candidate = proposal;
    } else {
      candidate = best_gains;
      model_move = false;
      rec.move = "hold";
    }
    rec.next = candidate;
    result.history.push_back(rec);
    result.responses.push_back(std::move(response));
    if (on_cycle) on_cycle(result.history.back());
    if (!learning && (s.monitor_experiments == 0 || monitored >= s.monitor_experiments)) break;
  }
  result.cycles = learn_cycles;
  result.experiments = static_cast<int>(result.history.size());
  result.best_gains = global_gains;
  result.best = global_eval;
  result.best_cost = global_cost;
  return result;
}

}  // namespace uslc
