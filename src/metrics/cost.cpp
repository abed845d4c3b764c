#include "uslc/metrics/cost.hpp"

#include <cmath>
#include <sstream>
#include <stdexcept>
#include <string_view>

namespace uslc {

namespace {

[[noreturn]] void fail(std::string_view what, double value, std::string_view rule) {
  std::ostringstream msg;
  msg.precision(17);
  msg << "CostOptions: " << what << " = " << value << " " << rule;
  throw std::invalid_argument(msg.str());
}

// The deviation, capped so that one term stays finite and a diverged indicator is the worst.
double capped(double deviation) noexcept {
  if (std::abs(deviation) < kDivergedPenalty) return deviation;
  return std::isnan(deviation) ? kDivergedPenalty : std::copysign(kDivergedPenalty, deviation);
}

}  // namespace

void CostOptions::validate() const {
  if (!std::isfinite(target.overshoot)) fail("target.overshoot", target.overshoot, "is not finite");
  if (!std::isfinite(target.error)) fail("target.error", target.error, "is not finite");
  if (!std::isfinite(target.rise_time)) fail("target.rise_time", target.rise_time, "is not finite");
  if (!std::isfinite(target.settling_time))
    fail("target.settling_time", target.settling_time, "is not finite");
  if (!(std::isfinite(weights.a) && weights.a >= 0.0)) fail("weights.a", weights.a, "must be >= 0");
  if (!(std::isfinite(weights.b) && weights.b >= 0.0)) fail("weights.b", weights.b, "must be >= 0");
  if (!(std::isfinite(weights.c) && weights.c >= 0.0)) fail("weights.c", weights.c, "must be >= 0");
  if (!(std::isfinite(weights.d) && weights.d >= 0.0)) fail("weights.d", weights.d, "must be >= 0");
  if (!(std::isfinite(window) && window >= 0.0)) fail("window", window, "must be finite and >= 0");
  if (!(std::isfinite(amplitude) && amplitude != 0.0))
    fail("amplitude", amplitude, "must be finite and non-zero");
  if (scale == CostScale::relative) {
    if (!(target.rise_time > 0.0))
      fail("target.rise_time", target.rise_time, "must be > 0 for the relative scale");
    if (!(target.settling_time > 0.0))
      fail("target.settling_time", target.settling_time, "must be > 0 for the relative scale");
  }
}

namespace {

//! The capped deviations (dσ, de, dtr, dtt) of eq. (4)-(5).
std::array<double, 4> deviations(const PaperIndicators& indicators, const CostOptions& options) {
  options.validate();
  if ((!indicators.rise_time || !indicators.settling_time) && options.window == 0.0)
    throw std::invalid_argument(
        "paper_cost: a time was not reached and options.window is 0; set it to the experiment "
        "duration after t0");
  const PaperTarget& target = options.target;
  const double tr = indicators.rise_time.value_or(options.window);
  const double tt = indicators.settling_time.value_or(options.window);

  double ds = target.overshoot - indicators.overshoot;
  double de, dtr, dtt;
  if (options.scale == CostScale::absolute) {
    de = target.error - indicators.error;
    dtr = target.rise_time - tr;
    dtt = target.settling_time - tt;
  } else {  // dimensionless: error as a signed fraction of the step, times of the target times
    de = target.error - indicators.error / options.amplitude;
    dtr = 1.0 - tr / target.rise_time;
    dtt = 1.0 - tt / target.settling_time;
  }
  return {capped(ds), capped(de), capped(dtr), capped(dtt)};
}

}  // namespace

double paper_cost(const PaperIndicators& indicators, const CostOptions& options) {
  const auto [ds, de, dtr, dtt] = deviations(indicators, options);
  const CostWeights& w = options.weights;
  return std::sqrt(w.a * ds * ds + w.b * de * de + w.c * dtr * dtr + w.d * dtt * dtt);
}

std::array<double, 4> paper_cost_residuals(const PaperIndicators& indicators,
                                           const CostOptions& options) {
  const auto [ds, de, dtr, dtt] = deviations(indicators, options);
  const CostWeights& w = options.weights;
  return {std::sqrt(w.a) * ds, std::sqrt(w.b) * de, std::sqrt(w.c) * dtr, std::sqrt(w.d) * dtt};
}

double step_norm(const std::array<double, 3>& delta_gains, StepNorm norm) noexcept {
  const auto [d1, d2, d3] = delta_gains;
  switch (norm) {
    case StepNorm::sum:
      return d1 + d2 + d3;
    case StepNorm::mixed:
      return std::sqrt(d1 * d1 + d2 * d2) + d3;
    case StepNorm::euclidean:
      return std::sqrt(d1 * d1 + d2 * d2 + d3 * d3);
  }
  return d1 + d2 + d3;  // unreachable for valid enum values
}

}  // namespace uslc
