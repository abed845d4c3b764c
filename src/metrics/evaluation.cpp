#include "uslc/metrics/evaluation.hpp"

#include <cmath>
#include <limits>
#include <vector>

namespace uslc {

StepEvaluation evaluate_response(const SampledResponse& measured, const EvaluationOptions& options) {
  StepEvaluation out;
  out.noise_std = estimate_noise_std(measured.y);
  out.denoised = !measured.diverged &&
                 out.noise_std > options.noise_threshold * std::abs(measured.amplitude);
  std::vector<double> clean;
  SampledResponse r = measured;
  if (out.denoised) {
    clean = denoise(measured.y, {.noise_std = out.noise_std});
    r.y = clean;
  }
  const double nan = std::numeric_limits<double>::quiet_NaN();
  std::optional<double> steady = options.steady_state;
  if (r.diverged) steady = nan;
  out.standard = standard_step_info(r.t, r.y, r.t0, steady, options.step_info);
  out.paper = paper_indicators(r.t, r.y, r.t0, r.amplitude);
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
