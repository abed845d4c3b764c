#pragma once
//! The paper's performance cost J = sqrt(H), eq. (4)-(5), and the gain step norms, eq. (3a)-(3c).

#include <array>

#include "uslc/metrics/paper_indicators.hpp"

namespace uslc {

//! The largest deviation |phi* - phi| one cost term can contribute. A non-finite indicator
//! (diverged run, y_end = 0) counts as this deviation, and so does any larger finite one, so J
//! stays finite and a diverged response costs at least sqrt(w)*1e6 for its term's weight w:
//! far above any converged response (whose deviations are fractions, output units and seconds
//! of order 1..1e3), while squares (1e12) stay far from double overflow.
inline constexpr double kDivergedPenalty = 1e6;

//! The paper's target [phi_sigma, phi_e, phi_tr, phi_tt] = [0.55 %, 0.01, 0.034 s, 0.021 s].
struct PaperTarget {
  double overshoot = 0.0055;     //!< phi_sigma* (fraction)
  double error = 0.01;           //!< phi_e* [output units]; relative scale: fraction of the step
  double rise_time = 0.034;      //!< phi_tr* [s]
  double settling_time = 0.021;  //!< phi_tt* [s]
};

struct CostWeights {
  double a = 0.6;  //!< overshoot weight
  double b = 0.3;  //!< error weight
  double c = 0.2;  //!< rise-time weight
  double d = 0.3;  //!< settling-time (95 %) weight
};

//! Which indicators a cost and a stop test use.
enum class IndicatorSet {
  paper,    //!< eq. (2): phi_sigma (fraction), phi_e, phi_tr (first reach of y*), phi_tt (95 %)
  standard  //!< step_info: overshoot/100, error, rise 10-90 % [s], settling time in the band [s]
};

enum class CostScale {
  absolute,  //!< eq. (4)-(5) as the paper: deviations in their own units
  relative   //!< scale-free: time deviations divided by the target time, error by the amplitude
};

struct CostOptions {
  PaperTarget target;
  CostWeights weights;
  CostScale scale = CostScale::absolute;
  double window = 0.0;     //!< experiment duration after t0 [s]: a not-reached time counts as this
  double amplitude = 1.0;  //!< the step y* [output units], sign included; relative scale only
  //! Throws std::invalid_argument for non-finite targets, negative or non-finite weights, a
  //! negative or non-finite window, a zero or non-finite amplitude, or (relative scale) a
  //! non-positive target time.
  void validate() const;
};

//! J = sqrt(H), eq. (4)-(5): H = a dσ^2 + b de^2 + c dtr^2 + d dtt^2 with d_x = phi*_x - phi_x
//! (relative scale: de = phi_e* - phi_e/amplitude, a signed fraction of the step so that mirrored
//! steps cost the same; dtr = 1 - phi_tr/phi_tr*, dtt likewise).
//! A not-reached time counts as options.window; each |d_x| is capped at kDivergedPenalty and a
//! non-finite one counts as kDivergedPenalty. Throws std::invalid_argument for invalid options,
//! or when a time was not reached and options.window is 0 (not set).
double paper_cost(const PaperIndicators& indicators, const CostOptions& options);

//! The weighted signed deviations whose norm is J: r = (sqrt(a) dσ, sqrt(b) de, sqrt(c) dtr,
//! sqrt(d) dtt), each |d_x| capped as in paper_cost (a non-finite one counts as +kDivergedPenalty).
//! paper_cost == |r|. Same errors as paper_cost.
std::array<double, 4> paper_cost_residuals(const PaperIndicators& indicators, const CostOptions& options);

enum class StepNorm {
  sum,       //!< Xi1 = d1 + d2 + d3, eq. (3a)
  mixed,     //!< Xi2 = sqrt(d1^2 + d2^2) + d3, eq. (3b)
  euclidean  //!< Xi3 = sqrt(d1^2 + d2^2 + d3^2), eq. (3c), the paper's choice
};

//! The size of a gain change (dKp, dKi, dKd) by eq. (3a)-(3c). NaN in, NaN out.
double step_norm(const std::array<double, 3>& delta_gains, StepNorm norm) noexcept;

}  // namespace uslc
