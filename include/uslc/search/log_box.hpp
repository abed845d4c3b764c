#pragma once
//! The box in ln K that uslc's searches move a gain in: two decades each way from where the
//! search starts, inside the gain limits. One rule for the tuner's refinements and model
//! proposals, the black-box baselines and the runtime's Nelder–Mead; header-only, noexcept and
//! allocation-free (the runtime runs it on a controller).

#include <cmath>
#include <limits>

namespace uslc {

//! The factor a search may move a gain by from its start, each way: two decades.
inline constexpr double kLogBoxFactor = 100.0;

template <class Scalar>
struct LogInterval {
  Scalar lo, hi;
};

//! One gain's interval in ln K: x0 (ln of the start) +- half_width, cut to [ln lower, ln upper]
//! (lower <= 0 bounds nothing below). It misses x0 if x0 lies outside the bounds, and is empty
//! (lo > hi) if the cut leaves nothing.
template <class Scalar>
LogInterval<Scalar> log_box(Scalar x0, Scalar lower, Scalar upper,
                            Scalar half_width = std::log(Scalar(kLogBoxFactor))) noexcept {
  const Scalar down = lower > 0 ? std::log(lower) : -std::numeric_limits<Scalar>::max();
  const Scalar up = std::log(upper);
  return {x0 - half_width > down ? x0 - half_width : down,
          x0 + half_width < up ? x0 + half_width : up};
}

//! The same, stretched to hold x0 (a search that starts at x0 even outside the bounds).
template <class Scalar>
LogInterval<Scalar> log_box_holding(Scalar x0, Scalar lower, Scalar upper,
                                    Scalar half_width = std::log(Scalar(kLogBoxFactor))) noexcept {
  const LogInterval<Scalar> box = log_box(x0, lower, upper, half_width);
  return {x0 < box.lo ? x0 : box.lo, x0 > box.hi ? x0 : box.hi};
}

}  // namespace uslc
