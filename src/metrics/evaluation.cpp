#include "uslc/metrics/evaluation.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <vector>

namespace uslc {
namespace {

//! A level the denoised response reaches only within its noise is not reached: a loop that
//! creeps up to y* from below never reaches it noise-free, and must not under noise either.
void confirm_crossings(PaperIndicators& p, const DenoisedSignal& d, const SampledResponse& r,
                       double gamma) {
  const auto from =
      static_cast<std::size_t>(std::lower_bound(r.t.begin(), r.t.end(), r.t0) - r.t.begin());
  const double s = r.amplitude > 0.0 ? 1.0 : -1.0;
  if (p.rise_time && !reaches_beyond_noise(d, from, r.amplitude, s, gamma)) p.rise_time.reset();
  if (p.settling_time && !reaches_beyond_noise(d, from, 0.95 * r.amplitude, s, gamma))
    p.settling_time.reset();
}

//! A crossing time re-read on one quadratic about it: a line's local estimate on the concave top
//! of a rise is low, which reads the crossing late (0.1 s of a 2.7 s rise at 1 % noise on
//! ah-fourlag-a0.5), and the first of many noisy samples over a level would read it early.
//! Kept as it is where the quadratic does not cross the level rising in its window.
void refine_crossing(std::optional<double>& time, double level, const SampledResponse& measured,
                     const DenoiseOptions& options) {
  if (!time) return;
  const std::span<const double> t = measured.t;
  const std::size_t n = t.size();
  if (n < 4) return;
  auto k = static_cast<std::size_t>(std::lower_bound(t.begin(), t.end(), measured.t0 + *time) -
                                    t.begin());
  k = std::clamp<std::size_t>(k, 1, n - 2);
  const LocalQuadratic q = local_quadratic(measured.y, k, options);
  const std::optional<double> x = q.crossing(level);
  const double s = measured.amplitude > 0.0 ? 1.0 : -1.0;
  if (!x || !(s * (q.b + 2.0 * q.c * *x) > 0.0)) return;
  const double refined = t[k] + *x * (t[k + 1] - t[k]) - measured.t0;
  if (refined >= 0.0) time = refined;
}

//! The standard error of a crossing time: the denoised level's over the slope where it crosses.
std::optional<double> crossing_std(const std::optional<double>& time, const DenoisedSignal& d,
                                   const SampledResponse& r) {
  if (!time) return 0.0;
  const std::size_t n = r.t.size();
  auto k = static_cast<std::size_t>(std::lower_bound(r.t.begin(), r.t.end(), r.t0 + *time) -
                                    r.t.begin());
  k = std::clamp<std::size_t>(k, 1, n - 2);
  const double slope = std::abs(d.y[k + 1] - d.y[k - 1]) / (r.t[k + 1] - r.t[k - 1]);
  const double window = (r.duration > 0.0 ? r.duration : r.t.back()) - r.t0;
  return slope > 0.0 ? std::min(window, d.std_error[k] / slope) : window;
}

//! What the noise leaves in the paper's indicators (PaperIndicators as standard errors).
PaperIndicators indicator_std(const PaperIndicators& p, const DenoisedSignal& d,
                              const SampledResponse& r) {
  const double end = d.y.back(), se_end = d.std_error.back();
  const double s = r.amplitude > 0.0 ? 1.0 : -1.0;
  std::size_t peak = 0;
  for (std::size_t k = 1; k < d.y.size(); ++k)
    if (s * d.y[k] > s * d.y[peak]) peak = k;
  PaperIndicators out;
  out.overshoot = std::hypot(d.std_error[peak], se_end) / std::abs(end);
  out.error = se_end;
  out.rise_time = crossing_std(p.rise_time, d, r);
  out.settling_time = crossing_std(p.settling_time, d, r);
  return out;
}

}  // namespace

StepEvaluation evaluate_response(const SampledResponse& measured,
                                 const EvaluationOptions& options) {
  StepEvaluation out;
  out.noise_std = estimate_noise_std(measured.y);
  out.denoised =
      !measured.diverged && out.noise_std > options.noise_threshold * std::abs(measured.amplitude);
  DenoisedSignal clean;
  SampledResponse r = measured;
  const DenoiseOptions denoising{.noise_std = out.noise_std};
  if (out.denoised) {
    clean = denoise(measured.y, denoising);
    r.y = clean.y;
  }
  const double nan = std::numeric_limits<double>::quiet_NaN();
  std::optional<double> steady = options.steady_state;
  if (r.diverged) steady = nan;
  out.standard = standard_step_info(r.t, r.y, r.t0, steady, options.step_info);
  out.paper = paper_indicators(r.t, r.y, r.t0, r.amplitude);
  if (out.denoised) {
    refine_crossing(out.paper.rise_time, r.amplitude, measured, denoising);
    refine_crossing(out.paper.settling_time, 0.95 * r.amplitude, measured, denoising);
    confirm_crossings(out.paper, clean, r, denoising.gamma);
    out.paper_std = indicator_std(out.paper, clean, r);
  }
  if (r.diverged) {
    out.paper.overshoot = nan;
    out.paper.error = nan;
  }
  std::vector<double> e(r.y.size());
  for (std::size_t i = 0; i < e.size(); ++i) e[i] = (r.t[i] >= r.t0 ? r.amplitude : 0.0) - r.y[i];
  out.integral =
      r.u.empty() ? integral_criteria(r.t, e, r.t0) : integral_criteria(r.t, e, r.u, r.t0);
  out.shape = response_shape(r.t, r.y, r.u, r.t0, r.amplitude);
  CostOptions cost = options.cost;
  cost.window = (r.duration > 0.0 ? r.duration : r.t.back()) - r.t0;
  cost.amplitude = r.amplitude;
  out.cost = paper_cost(out.paper, cost);
  if (options.sensitivity) out.sensitivity = estimate_sensitivity_peak(r, *options.sensitivity);
  return out;
}

}  // namespace uslc
