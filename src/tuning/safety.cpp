#include "uslc/tuning/safety.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <stdexcept>

#include "uslc/safety/experiment_bounds.hpp"
#include "uslc/support/shown_input.hpp"

namespace uslc {
namespace {

std::string g4(double v) { return shown_number(v, 4); }

bool outside(double y, double u, const SafetyLimits& l) {
  return outside_bounds(y, u, l.y_min, l.y_max, l.max_abs_u);
}

}  // namespace

void SafetyConstraints::validate() const {
  const auto require = [](bool ok, const std::string& what) {
    if (!ok) throw std::invalid_argument("safety: " + what);
  };
  require(std::isfinite(max_overshoot) && max_overshoot >= 0.0,
          "max_overshoot must be finite and >= 0 (0: the default)");
  require(!std::isnan(y_min) && !std::isnan(y_max) && y_min < y_max, "y_min must be < y_max");
  require(std::isfinite(max_abs_u) && max_abs_u >= 0.0,
          "max_abs_u must be finite and >= 0 (0: the default)");
  require(persistence >= 1 && persistence <= 1000, "persistence must be in [1, 1000]");
}

double peak_abs_u(const StepResponse& r) {
  double peak = 0.0;
  for (double u : r.u) peak = std::max(peak, std::isfinite(u) ? std::abs(u) : HUGE_VAL);
  return peak;
}

SafetyLimits resolve_safety(const SafetyConstraints& c, const StepResponse& initial,
                            const StepEvaluation& e, const PidSettings& pid,
                            const ExperimentSettings& x) {
  c.validate();
  SafetyLimits l;
  const double initial_overshoot = e.standard.overshoot / 100.0;
  l.max_overshoot =
      c.max_overshoot > 0.0 ? c.max_overshoot : default_max_overshoot(initial_overshoot);
  l.y_min = c.y_min;
  l.y_max = c.y_max;
  l.persistence = c.persistence;
  l.resolved = true;
  const double lo = std::max(pid.u_min, x.actuator_min), hi = std::min(pid.u_max, x.actuator_max);
  l.max_abs_u = c.max_abs_u > 0.0 ? c.max_abs_u : default_max_abs_u(lo, hi, peak_abs_u(initial));
  return l;
}

std::size_t first_crossing(const StepResponse& r, const SafetyLimits& l) {
  const std::size_t n = std::min(r.y.size(), r.u.size());
  PersistentCrossing crossing;
  for (std::size_t k = 0; k < n; ++k)
    if (crossing.add(outside(r.y[k], r.u[k], l), l.persistence))
      return k + 1 - static_cast<std::size_t>(crossing.run());
  return n;
}

bool abort_at_crossing(StepResponse& r, const SafetyLimits& l) {
  const std::size_t k = first_crossing(r, l);
  if (k >= std::min(r.y.size(), r.u.size())) return false;
  const std::size_t end = k + static_cast<std::size_t>(l.persistence);
  for (auto* v : {&r.t, &r.r, &r.y, &r.u, &r.e}) v->resize(std::min(end, v->size()));
  r.aborted = true;
  return true;
}

bool ends_past_a_bound(const StepResponse& r, const SafetyLimits& l) {
  const std::size_t n = std::min(r.y.size(), r.u.size()),
                    p = static_cast<std::size_t>(l.persistence);
  if (n < p) return false;
  for (std::size_t k = n - p; k < n; ++k)
    if (!outside(r.y[k], r.u[k], l)) return false;
  return true;
}

std::string safety_violation(const StepResponse& r, const StepEvaluation& e,
                             const SafetyLimits& l) {
  if (r.diverged) return "diverged";
  if (const std::size_t k = first_crossing(r, l); k < std::min(r.y.size(), r.u.size())) {
    const double y = r.y[k], u = r.u[k];
    if (!(std::abs(u) <= l.max_abs_u))
      return "|u| " + g4(std::abs(u)) + " > " + g4(l.max_abs_u) + " at t = " + g4(r.t[k]);
    return "y " + g4(y) + " outside [" + g4(l.y_min) + ", " + g4(l.y_max) +
           "] at t = " + g4(r.t[k]);
  }
  // Under noise the overshoot is a reading with a standard error: only a lead beyond 3 of
  // them breaks the limit (noise alone must not; 0 without noise).
  const double os = e.standard.overshoot / 100.0, noise = 3.0 * e.paper_std.overshoot;
  if (std::isfinite(os) && os - noise > l.max_overshoot)
    return "overshoot " + g4(100.0 * os) + "% > " + g4(100.0 * l.max_overshoot) + "%" +
           (noise > 0.0 ? " beyond its noise (3 standard errors: " + g4(100.0 * noise) + "%)" : "");
  return {};
}

}  // namespace uslc
