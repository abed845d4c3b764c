#include "uslc/policy/features.hpp"

#include <algorithm>
#include <cmath>

namespace uslc {
namespace {

constexpr double kLogLimit = 12.0;  // e^12 ~ 1.6e5: further out carries no extra information

double clamp_or(double v, double lo, double hi, double if_nan) noexcept {
  if (std::isnan(v)) return if_nan;
  return std::clamp(v, lo, hi);
}

//! ln(a / b) clamped; a <= 0 or NaN maps to the lower end, +inf to the upper.
double log_ratio(double a, double b) noexcept {
  if (!(b > 0.0)) return 0.0;
  if (std::isnan(a) || a <= 0.0) return -kLogLimit;
  return clamp_or(std::log(a / b), -kLogLimit, kLogLimit, kLogLimit);
}

}  // namespace

const std::array<std::string_view, kFeatureCount>& feature_names() noexcept {
  static const std::array<std::string_view, kFeatureCount> names = {
      "paper_overshoot", "paper_error",     "log_rise_ratio",  "log_settle95_ratio",
      "overshoot",       "log_settling",    "undershoot",      "log_iae",
      "log_ti",          "log_td",          "log_n",           "diverged",
      "log_loop_gain",   "log_y_variation", "log_u_variation", "log_peak_time",
      "sign_changes"};
  return names;
}

void compute_features(const StepEvaluation& e, bool diverged, const PidGains& g,
                      const FeatureContext& c, std::span<double, kFeatureCount> out) noexcept {
  const double t_star = c.target.settling_time > 0.0 ? c.target.settling_time : 1.0;
  const double window = c.window > 0.0 ? c.window : 1.0;
  const double amplitude = std::abs(c.amplitude) > 0.0 ? std::abs(c.amplitude) : 1.0;
  const auto time_or_window = [&](const std::optional<double>& t) {
    return t && std::isfinite(*t) ? *t : window;
  };
  out[0] = diverged ? 5.0 : clamp_or(e.paper.overshoot, -1.0, 5.0, 5.0);
  out[1] = diverged ? -5.0 : clamp_or(e.paper.error / c.amplitude, -5.0, 5.0, -5.0);
  out[2] = log_ratio(time_or_window(e.paper.rise_time), c.target.rise_time);
  out[3] = log_ratio(time_or_window(e.paper.settling_time), c.target.settling_time);
  out[4] = diverged ? 5.0 : clamp_or(e.standard.overshoot / 100.0, 0.0, 5.0, 5.0);
  const double settling = std::isfinite(e.standard.settling_time) ? e.standard.settling_time : window;
  out[5] = diverged ? log_ratio(window, t_star) : log_ratio(settling, t_star);
  out[6] = diverged ? 5.0 : clamp_or(e.standard.undershoot / 100.0, 0.0, 5.0, 5.0);
  out[7] = diverged ? kLogLimit : log_ratio(e.integral.iae, amplitude * t_star);
  out[8] = g.ki > 0.0 && g.kp > 0.0 ? log_ratio(g.kp / g.ki, t_star) : kLogLimit;
  out[9] = g.kd > 0.0 && g.kp > 0.0 ? log_ratio(g.kd / g.kp, t_star) : -kLogLimit;
  out[10] = log_ratio(g.n * t_star, 1.0);
  out[11] = diverged ? 1.0 : 0.0;
  // Shape: how hard the controller works at the end and how much everything moves.
  const ResponseShape& s = e.shape;
  const bool has_u = s.u_variation > 0.0 || s.u_final != 0.0;
  const double kp_r = std::abs(g.kp) * amplitude;
  // u_final = 0 (an integrating plant) is an infinite DC loop gain: the upper end.
  out[12] = diverged || !has_u ? 0.0
            : std::abs(s.u_final) > 0.0 ? log_ratio(kp_r, std::abs(s.u_final))
                                        : kLogLimit;
  out[13] = diverged ? kLogLimit : log_ratio(s.y_variation, amplitude);
  out[14] = diverged ? kLogLimit : (has_u ? log_ratio(s.u_variation, kp_r) : 0.0);
  out[15] = diverged ? log_ratio(window, t_star)
                     : log_ratio(std::isfinite(e.standard.peak_time) ? e.standard.peak_time : window,
                                 t_star);
  out[16] = diverged ? 2.0 : std::min(s.error_sign_changes, 20) / 10.0;
}

}  // namespace uslc
