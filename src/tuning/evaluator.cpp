#include "uslc/tuning/evaluator.hpp"

#include <algorithm>
#include <cmath>

#include "uslc/tuning/tuner.hpp"

namespace uslc {
namespace {

//! The indicators the cost sees, in the paper's shape.
PaperIndicators cost_indicators(const StepEvaluation& e, IndicatorSet set) {
  if (set == IndicatorSet::paper) return e.paper;
  const auto time = [](double t) {
    return std::isfinite(t) ? std::optional<double>(t) : std::nullopt;
  };
  return {e.standard.overshoot / 100.0, e.paper.error, time(e.standard.rise_time),
          time(e.standard.settling_time)};
}

CostOptions cost_options(const TunerSettings& s, double window, double amplitude) {
  CostOptions options = s.cost;
  options.window = window;
  options.amplitude = amplitude;
  return options;
}

//! How the responses of this environment are read for the sensitivity estimate.
std::optional<SensitivityOptions> sensitivity_options(const Environment& env,
                                                      const TunerSettings& s, bool always) {
  if (s.max_sensitivity == 0.0 && !always) return std::nullopt;
  SensitivityOptions o;
  const PidSettings& pid = env.controller();
  o.time = env.settings().mode == ControllerMode::discrete ? SensitivityTime::discrete
                                                           : SensitivityTime::continuous;
  o.u_min = std::max(pid.u_min, env.settings().actuator_min);
  o.u_max = std::min(pid.u_max, env.settings().actuator_max);
  return o;
}

//! What turns a response into S with setpoint weights != 1 (empty for b = c = 1): the
//! controller's C / C_r with these gains.
std::function<std::complex<double>(double, double)> path_ratio(PidSettings controller,
                                                               const PidGains& gains,
                                                               SensitivityTime time) {
  if (controller.setpoint_weight_p == 1.0 && controller.setpoint_weight_d == 1.0) return {};
  controller.gains = gains;
  return [controller, discrete = time == SensitivityTime::discrete](double w, double h) {
    return feedback_over_reference_path(controller, w, h, discrete);
  };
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

}  // namespace

Evaluator::Evaluator(const Environment& environment, const TunerSettings& settings,
                     bool estimate_ms)
    : settings_(settings),
      controller_(environment.controller()),
      sensitivity_(sensitivity_options(environment, settings, estimate_ms)) {}

Trial Evaluator::evaluate(const StepResponse& r, const PidGains& gains) const {
  const TunerSettings& s = settings_;
  EvaluationOptions options;
  options.cost = s.cost;
  options.sensitivity = sensitivity_;
  if (options.sensitivity)
    options.sensitivity->path_ratio = path_ratio(controller_, gains, options.sensitivity->time);
  Trial t;
  t.gains = gains;
  t.diverged = r.diverged;
  t.aborted = r.aborted;
  t.evaluation = evaluate_response(r.sampled(), options);
  t.evaluation.cost = tuning_cost(t.evaluation, s, r.duration - r.t0, r.amplitude);
  t.cost = t.evaluation.cost;
  t.cost_std = tuning_cost_std(t.evaluation, s, r.duration - r.t0, r.amplitude);
  const double ms_excess = r.diverged ? 0.0 : sensitivity_excess(t.evaluation, s);
  const double overshoot_excess = r.diverged ? 0.0 : Evaluator::overshoot_excess(t.evaluation.standard.overshoot, s.overshoot_limit);
  t.too_sensitive = ms_excess > 0.0;
  t.over_overshoot_limit = overshoot_excess > 0.0;
  t.merit = merit(t.cost, ms_excess + overshoot_excess);
  t.sample = {log_gains(gains), tuning_residuals(t.evaluation, s, r.duration - r.t0, r.amplitude),
              !r.diverged && !r.aborted && smooth(t.evaluation, s)};
  return t;
}

void Evaluator::judge_safety(Trial& t, const StepResponse& r, const SafetyLimits& limits) {
  t.unsafe_reason = safety_violation(r, t.evaluation, limits);
  if (t.aborted && t.unsafe_reason.empty()) t.unsafe_reason = "aborted";
  t.unsafe = !t.unsafe_reason.empty();
  if (t.unsafe && !t.diverged) t.merit += kUnsafe;
}

Trial Evaluator::refused(const PidGains& gains, std::string reason) {
  Trial t;
  t.gains = gains;
  t.cost = kUnsafe;
  t.merit = 2.0 * kUnsafe;
  t.unsafe = true;
  t.refused = true;
  t.unsafe_reason = std::move(reason);
  t.sample = {log_gains(gains), {}, false};
  return t;
}

double tuning_cost(const StepEvaluation& e, const TunerSettings& s, double window,
                   double amplitude) {
  return paper_cost(cost_indicators(e, s.indicators), cost_options(s, window, amplitude));
}

double tuning_cost_std(const StepEvaluation& e, const TunerSettings& s, double window,
                       double amplitude) {
  if (!e.denoised) return 0.0;
  const PaperIndicators p = cost_indicators(e, s.indicators);
  const CostOptions options = cost_options(s, window, amplitude);
  const double j = paper_cost(p, options);
  const PaperIndicators& se = e.paper_std;
  double variance = 0.0;
  const auto moved = [&](PaperIndicators q) { variance += std::pow(paper_cost(q, options) - j, 2); };
  moved({p.overshoot + se.overshoot, p.error, p.rise_time, p.settling_time});
  moved({p.overshoot, p.error + se.error, p.rise_time, p.settling_time});
  if (p.rise_time && se.rise_time)
    moved({p.overshoot, p.error, *p.rise_time + *se.rise_time, p.settling_time});
  if (p.settling_time && se.settling_time)
    moved({p.overshoot, p.error, p.rise_time, *p.settling_time + *se.settling_time});
  return std::sqrt(variance);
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

}  // namespace uslc
