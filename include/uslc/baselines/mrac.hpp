#pragma once
//! A model-reference adaptive baseline (the MIT rule), as the paper's "traditional model-based
//! adaptive method": the PID gains adapt so that the loop's step response follows a reference
//! model y_m = w^2/(s^2 + 2 z w s + w^2) chosen from the target (overshoot -> z, rise time -> w).
//! The Environment runs whole experiments with fixed gains, so the adaptation is trial to trial:
//! after each experiment, the MIT rule's gradient
//!   dJm/dtheta_j = integral e_m(t) * psi_j(t) dt,   e_m = y - y_m,
//! with the sensitivities psi_j approximated, as the MIT rule does, by the regressors of the PID
//! (e, integral e, filtered -dy/dt) filtered through the reference model, gives a normalised
//! (Gauss-Newton per gain) update theta_j -= gamma * int(e_m psi_j) / int(psi_j^2), clamped by
//! the per-update change factor and bounds of TunerSettings::limits. docs/BASELINES.md.

#include "uslc/tuning/tuner.hpp"

namespace uslc {

struct MracOptions {
  double adaptation_gain = 0.5;  //!< gamma of the normalised MIT rule
  //! After a diverged experiment or one with J > worse_factor * best J, go back to the best
  //! gains and halve gamma (the safety rule every tuner here has).
  double worse_factor = 2.0;
  double min_adaptation_gain = 1e-3;  //!< below this the adaptation has stalled
  //! Throws std::invalid_argument naming the bad value.
  void validate() const;
};

//! The reference model's damping and natural frequency for the settings' target: z from the
//! overshoot (at least 0.5 %), w such that the model meets the rise time (paper: first reach of
//! y*; standard: the 10-90 % time, approx. (1 - 0.4167 z + 2.917 z^2)/w).
struct ReferenceModel {
  double damping = 0.0;    //!< z
  double frequency = 0.0;  //!< w [rad/s]
};
ReferenceModel reference_model(const TunerSettings& settings);

//! Runs the MIT rule from the initial gains for up to max_cycles experiments, with the stop and
//! best-so-far rules of the tuner. History records: move "mrac", step = gamma. Throws
//! std::invalid_argument for invalid settings.
TuningResult tune_mrac(Environment& environment, const PidGains& initial,
                       const TunerSettings& settings, const MracOptions& options = {},
                       const CycleCallback& on_cycle = {});

}  // namespace uslc
