#pragma once
//! The stability margins of a PID loop on a transfer-function model, as an engineer reads them
//! off a Bode or Nyquist plot (MATLAB's margin/allmargin): gain and phase margins with their
//! crossover frequencies, the delay margin, Ms and Mt, and whether the closed loop is stable.

#include <vector>

#include "uslc/control/pid.hpp"
#include "uslc/plant/transfer_function.hpp"

namespace uslc {

struct LoopMargins {
  //! Closed-loop stability from the poles of the loop; a delay enters as a cascade of
  //! kDelaySections first-order all-pass sections (phase error < 0.2 % up to w L = 5).
  bool stable = false;
  //! 1/|L| where L(jw) = C(jw) G(jw) crosses the negative real axis: of all crossings, the one
  //! nearest 1 on a log scale (the smallest margin either way); +inf when L never crosses.
  double gain_margin = 0.0;
  double phase_crossover = 0.0;  //!< its frequency [rad/s]; NaN when none
  //! arg(-L) [degrees] where |L| = 1: of all crossings, the smallest in magnitude; +inf when
  //! |L| never crosses 1.
  double phase_margin = 0.0;
  double gain_crossover = 0.0;  //!< its frequency [rad/s]; NaN when none
  //! The extra delay the loop tolerates: the smallest phase margin [rad] / crossover over the
  //! crossings with a positive margin [s]; +inf without a gain crossover, 0 when a margin <= 0.
  double delay_margin = 0.0;
  double ms = 0.0;            //!< max |1/(1 + L)| (each grid maximum refined)
  double ms_frequency = 0.0;  //!< where it peaks [rad/s]
  double mt = 0.0;            //!< max |L/(1 + L)| (likewise)
  double w_min = 0.0;         //!< the grid searched [rad/s]: 1e-3 x the slowest corner ...
  double w_max = 0.0;         //!< ... to 1e3 x the fastest (poles, zeros, 1/L, N, Ki/Kp, Kp/Kd)
};

inline constexpr int kDelaySections = 40;

//! The margins of the PID `gains` on `model` (proper, with an optional delay). The frequency
//! axis is a log grid of 400 points per decade over [w_min, w_max]; each crossing is refined by
//! bisection and each maximum of |S| and |T| by golden-section search, to 1e-12 relative. Throws std::invalid_argument for an improper model, a zero
//! controller or non-finite gains.
LoopMargins loop_margins(const TransferFunction& model, const PidGains& gains);

//! LoopMargins::stable alone (the closed loop's poles, the delay as its all-pass sections): a
//! fraction of loop_margins' cost.
bool closed_loop_stable(const TransferFunction& model, const PidGains& gains);

//! Gain margin in decibels, 20 log10(gm); +inf for +inf.
double to_decibels(double gain_margin);

}  // namespace uslc
