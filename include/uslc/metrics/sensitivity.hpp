#pragma once
//! Model-free estimate of the maximum sensitivity Ms = max_w |S(jw)|, S = 1/(1 + C G), from the
//! samples of one closed-loop step experiment (the loop at rest, r steps by A at t0).
//!
//! For an LTI loop e = S r, so S(jw) = jw E(jw) e^{jw t0} / A. With y held constant after the
//! last sample (the exact tail of a settled step) integration by parts gives, exactly,
//!   S(jw) = 1 - Dy(jw)/A,  Dy(jw) = y(t0) + integral_{t0}^{T} y'(t) e^{-jw (t - t0)} dt,
//! and y is integrated exactly as a piecewise-linear signal (continuous time) or taken as the
//! sample sequence (discrete time: S_d(e^{jwh}) of the digital loop, exact). With setpoint
//! weights b, c != 1 the reference path differs from the feedback path C: then
//! S = 1 - (C / C_r) Dy / A with C_r = Kp b + Ki/s + Kd N c s/(s + N), which needs the controller
//! (SensitivityOptions::path_ratio).
//! A saturated u makes the loop nonlinear (e/r is not S): refused (flagged, no number).
//! See docs/SENSITIVITY.md for the accuracy measured against the model.

#include <complex>
#include <functional>
#include <limits>
#include <span>
#include <string_view>

#include "uslc/metrics/sampled_response.hpp"

namespace uslc {

enum class SensitivityTime {
  continuous,  //!< analog loop: y piecewise linear between samples, S(jw)
  discrete     //!< digital PID at the sample time: S_d(e^{jwh}), h the (uniform) sample spacing
};

//! Why an estimate is not reliable.
enum class SensitivityIssue {
  none,          //!< reliable
  diverged,      //!< the experiment diverged or holds non-finite samples
  too_short,     //!< fewer than 8 samples from t0 on
  not_at_rest,   //!< |y(t0)| > settle_tolerance |A|: e is not S r
  not_settled,   //!< y still moves over the window's tail (see settle_tolerance)
  saturated,     //!< a u sample at a limit (u_min/u_max): the loop was not linear
  peak_at_edge,  //!< |S| still rises above 1 at the top of the usable band: the peak lies above
  noise_limited  //!< noise cut the band below required_rise_multiple / rise time: a peak may lie above
};

std::string_view to_string(SensitivityIssue issue) noexcept;

struct SensitivityOptions {
  SensitivityTime time = SensitivityTime::continuous;
  int points_per_decade = 40;     //!< log grid density; the maximum is then refined
  //! The band's top: at most rise_multiple / (10-90 % rise time of y) [rad/s] (a step barely
  //! excites the loop above it) and nyquist_fraction * pi / h.
  double rise_multiple = 100.0;
  double nyquist_fraction = 0.5;
  //! ... and below where the measurement noise, estimated from the tail, is expected to move
  //! |S| by more than noise_limit (rms): noise enters Dy amplified by w.
  double noise_limit = 0.02;
  //! If noise cuts the band below this / rise time, the estimate is flagged noise_limited (the
  //! sensitivity peaks of the loops tested lie below 20 / rise time, robust ones far lower).
  double required_rise_multiple = 10.0;
  //! Settled: max |y - y_end| over the last settle_fraction of the window <= settle_tolerance |A|.
  double settle_tolerance = 0.01;
  double settle_fraction = 0.2;
  //! Limits anywhere in the loop (the PID's and the actuator's): a u sample within 1e-9 of a
  //! finite one flags the response saturated. u must be recorded for this check.
  double u_min = -std::numeric_limits<double>::infinity();
  double u_max = std::numeric_limits<double>::infinity();
  //! With setpoint weights b, c != 1: C / C_r at w [rad/s], h the sample spacing (z = e^{jwh}
  //! in discrete time), from whoever knows the controller (metrics knows none; for uslc's PID,
  //! control/pid.hpp's feedback_over_reference_path). Empty: b = c = 1, S = 1 - Dy / A.
  std::function<std::complex<double>(double w, double h)> path_ratio;
  //! Throws std::invalid_argument naming the bad value.
  void validate() const;
};

struct SensitivityEstimate {
  //! Estimated Ms; NaN when not computed (diverged, too short, saturated, not at rest); a lower
  //! bound of the band's maximum for peak_at_edge and noise_limited; for not_settled the same
  //! transform with y held from the window's end, an approximation: a loop still ringing shows
  //! its resonance, a sluggish one still creeping towards y* moves |S| little.
  double peak = 0.0;
  double frequency = 0.0;  //!< where it is [rad/s] (NaN when not computed)
  bool reliable = false;   //!< issue == none
  SensitivityIssue issue = SensitivityIssue::none;
  double w_min = 0.0, w_max = 0.0;  //!< the band searched [rad/s]
  double tail_deviation = 0.0;      //!< max |y - y_end| over the tail, / |A|
  //! y moves one way over the tail (it never turns back by more than a tenth of the deviation
  //! or 4 noise stds): the loop creeps towards its end value rather than rings about it.
  bool tail_creeping = true;
  //! not_settled and uniform samples: y was continued past the window by two decaying modes
  //! fitted to the increments of its last two fifths (to 10 % rms) before the transform, rather
  //! than held at its last sample.
  bool tail_extrapolated = false;
  //! not_settled and not extrapolated because the modes that fit the tail include one that does
  //! not decay: the loop is not stable over the window (Ms unbounded as far as it shows).
  bool tail_growing = false;
  double noise = 0.0;               //!< estimated measurement noise std [output units]
};

//! Ms of the loop that produced the response: the maximum of |S| over the band [1/window,
//! w_max] on the log grid, its largest local maxima refined; in continuous time at least 1 (|S| -> 1
//! as w -> inf for a strictly proper loop). Not reliable (issue set) for diverged, unsettled,
//! saturated or not-at-rest responses (peak NaN; approximate if unsettled) and when the peak may lie above the band. Non-uniform sample times are accepted in
//! continuous time (slower: one sin/cos per sample and frequency).
//! Throws std::invalid_argument on empty, mismatched or non-increasing samples, t0 outside the
//! window, a zero amplitude, invalid options, and (discrete time)
//! non-uniform samples or t0 off the sample grid.
SensitivityEstimate estimate_sensitivity_peak(const SampledResponse& response,
                                              const SensitivityOptions& options = {});

//! S at the given frequencies [rad/s] (> 0) from the same formula, no checks of settling: for
//! plots and tests. out.size() must equal w.size(). Throws as estimate_sensitivity_peak.
void estimate_sensitivity(const SampledResponse& response, const SensitivityOptions& options,
                          std::span<const double> w, std::span<std::complex<double>> out);

}  // namespace uslc
