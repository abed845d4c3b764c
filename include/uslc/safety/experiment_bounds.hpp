#pragma once
//! The bounds an experiment must stay within and their defaults, one rule for the tuner
//! (tuning/safety.hpp) and the runtime (runtime/self_tuning_pid.hpp): header-only, noexcept and
//! allocation-free, for any floating-point Scalar (docs/TUNING.md, "Safety constraints").

#include <cmath>
#include <limits>

namespace uslc {

//! The default overshoot bound (a fraction of the step): no tighter than the initial loop's
//! own, which ran safely.
inline constexpr double kDefaultMaxOvershoot = 0.3;
//! Where the loop has no finite output limits, the default |u| bound is this many times the
//! initial loop's peak |u|.
inline constexpr double kDefaultEffortFactor = 10.0;
//! A bound counts as crossed only over this many samples in a row: noise alone does not trip it.
inline constexpr int kDefaultBoundPersistence = 3;

//! max(the initial loop's overshoot, kDefaultMaxOvershoot); the default alone when the initial
//! overshoot is not finite.
template <class Scalar>
Scalar default_max_overshoot(Scalar initial_overshoot) noexcept {
  const Scalar floor = Scalar(kDefaultMaxOvershoot);
  return std::isfinite(initial_overshoot) && initial_overshoot > floor ? initial_overshoot : floor;
}

//! The output limits' larger magnitude where both are finite (u cannot pass them), else
//! kDefaultEffortFactor x the initial loop's peak |u|, else no bound (infinity).
template <class Scalar>
Scalar default_max_abs_u(Scalar u_min, Scalar u_max, Scalar initial_peak_abs_u) noexcept {
  if (std::isfinite(u_min) && std::isfinite(u_max))
    return std::abs(u_min) > std::abs(u_max) ? std::abs(u_min) : std::abs(u_max);
  if (std::isfinite(initial_peak_abs_u) && initial_peak_abs_u > 0)
    return Scalar(kDefaultEffortFactor) * initial_peak_abs_u;
  return std::numeric_limits<Scalar>::infinity();
}

//! True when y lies outside [y_min, y_max] or |u| above max_abs_u (NaN is outside).
template <class Scalar>
bool outside_bounds(Scalar y, Scalar u, Scalar y_min, Scalar y_max, Scalar max_abs_u) noexcept {
  return !(y >= y_min && y <= y_max) || !(std::abs(u) <= max_abs_u);
}

//! Counts samples past a bound in a row; crossed once persistence of them have come.
class PersistentCrossing {
 public:
  //! One sample; true from the persistence-th sample in a row that is past.
  bool add(bool past, int persistence) noexcept {
    run_ = past ? run_ + 1 : 0;
    return run_ >= persistence;
  }
  void reset() noexcept { run_ = 0; }
  int run() const noexcept { return run_; }

 private:
  int run_ = 0;
};

}  // namespace uslc
