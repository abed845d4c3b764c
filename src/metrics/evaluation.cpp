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
  const auto from = static_cast<std::size_t>(std::lower_bound(r.t.begin(), r.t.end(), r.t0) - r.t.begin());
  const double s = r.amplitude > 0.0 ? 1.0 : -1.0;
  if (p.rise_time && !reaches_beyond_noise(d, from, r.amplitude, s, gamma)) p.rise_time.reset();
  if (p.settling_time && !reaches_beyond_noise(d, from, 0.95 * r.amplitude, s, gamma))
    p.settling_time.reset();
}

//! The standard error of a crossing time: the denoised level's over the slope where it crosses.
std::optional<double> crossing_std(const std::optional<double>& time, const DenoisedSignal& d,
                                   const SampledResponse& r) {
  if (!time) return 0.0;
  const std::size_t n = r.t.size();
  auto k = static_cast<std::size_t>(std::lower_bound(r.t.begin(), r.t.end(), r.t0 + *time) - r.t.begin());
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

StepEvaluation evaluate_response(const SampledResponse& measured, const EvaluationOptions& options) {
  StepEvaluation out;
  out.noise_std = estimate_noise_std(measured.y);
  out.denoised = !measured.diverged &&
                 out.noise_std > options.noise_threshold * std::abs(measured.amplitude);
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
    confirm_crossings(out.paper, clean, r, denoising.gamma);
    out.paper_std = indicator_std(out.paper, clean, r);
  }
  if (r.diverged) {
    out.paper.overshoot = nan;
    out.paper.error = nan;
  }
  std::vector<double> e(r.y.size());
  for (std::size_t i = 0; i < e.size(); ++i) e[i] = (r.t[i] >= r.t0 ? r.amplitude : 0.0) - r.y[i];
  out.integral = r.u.empty() ? integral_criteria(r.t, e, r.t0)
                             : integral_criteria(r.t, e, r.u, r.t0);
  out.shape = response_shape(r.t, r.y, r.u, r.t0, r.amplitude);
  CostOptions cost = options.cost;
  cost.window = (r.duration > 0.0 ? r.duration : r.t.back()) - r.t0;
  cost.amplitude = r.amplitude;
  out.cost = paper_cost(out.paper, cost);
  if (options.sensitivity) out.sensitivity = estimate_sensitivity_peak(r, *options.sensitivity);
  return out;
}

}  // namespace uslc
