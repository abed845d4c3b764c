#pragma once
//! The policy's input: scale-free features of one step response and the current PID's shape.
//! The same function feeds the dataset, the online tuner and the real-time runtime.

#include <array>
#include <span>
#include <string_view>

#include "uslc/control/pid.hpp"
#include "uslc/metrics/evaluation.hpp"

namespace uslc {

inline constexpr int kFeatureCount = 17;

//! What the features are measured against.
struct FeatureContext {
  PaperTarget target;     //!< the target phi*; its times set the time scale T* = settling_time
  double window = 0.0;    //!< experiment window after t0 [s]: a not-reached time counts as this
  double amplitude = 1.0; //!< reference step
};

//! Names in order, as stored in model files.
const std::array<std::string_view, kFeatureCount>& feature_names() noexcept;

//! Fills out with the features (all finite, clamped to documented ranges):
//!  0 paper overshoot phi_sigma          1 paper error phi_e / amplitude
//!  2 ln(phi_tr / phi_tr*)               3 ln(phi_tt / phi_tt*)
//!  4 standard overshoot / 100           5 ln(settling time / T*)
//!  6 undershoot / 100                   7 ln(IAE / (|amplitude| T*))
//!  8 ln(Ti / T*), Ti = Kp/Ki            9 ln(Td / T*), Td = Kd/Kp
//! 10 ln(N T*)                          11 diverged (0 or 1)
//! 12 ln(Kp |amplitude| / |u_final|): the loop's DC gain Kp G(0) (0 without u)
//! 13 ln(output variation / |amplitude|)  14 ln(input variation / (Kp |amplitude|))
//! 15 ln(peak time / T*)                 16 error sign changes / 10 (at most 2)
//! Not-reached times count as the window, diverged responses take the ends of the ranges.
void compute_features(const StepEvaluation& evaluation, bool diverged, const PidGains& gains,
                      const FeatureContext& context, std::span<double, kFeatureCount> out) noexcept;

}  // namespace uslc
