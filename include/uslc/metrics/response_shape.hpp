#pragma once
//! Shape descriptors of a sampled step response beyond the standard and paper indicators: how
//! hard the controller works at the end (which, with the gains, tells the loop's DC gain), how
//! much the output and the input move (oscillation), and how often the error changes sign.
//! The policy's features use them; every field is a running sum or a tail mean, so a streaming
//! analyzer computes the same numbers sample by sample.

#include <span>

namespace uslc {

struct ResponseShape {
  double u_final = 0.0;            //!< mean of u over the last tail_fraction of the window; 0 without u
  double u_variation = 0.0;        //!< sum |u[k+1] - u[k]| over the window; 0 without u
  double y_variation = 0.0;        //!< sum |y[k+1] - y[k]| over the window
  int error_sign_changes = 0;      //!< sign changes of e = r - y (zeros skipped) over the window
};

inline constexpr double kShapeTailFraction = 0.1;

//! Over the samples with t >= t0 (the window ends at the last sample): e = amplitude - y.
//! u may be empty (no input recorded). Non-finite samples propagate into the sums.
//! Throws std::invalid_argument on bad samples (as integral_criteria) or a u of another length.
ResponseShape response_shape(std::span<const double> t, std::span<const double> y,
                             std::span<const double> u, double t0, double amplitude);

//! The same without the checks, for validated data.
ResponseShape response_shape_unchecked(std::span<const double> t, std::span<const double> y,
                                       std::span<const double> u, double t0,
                                       double amplitude) noexcept;

}  // namespace uslc
