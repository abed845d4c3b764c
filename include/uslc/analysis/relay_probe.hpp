#pragma once
//! The closed-loop start for a plant the open-loop step refuses as unstable: a relay-feedback
//! test (Åström and Hägglund's autotuner, control/relay.hpp) holds the plant about its
//! operating point in a bounded oscillation (|u| = d throughout) and gives one point of its
//! frequency response, from which a start and a time scale follow (methods/plant_case.hpp).
//!
//! Why a relay with hysteresis: without one, a sampled relay on a plant of relative degree 2
//! or more oscillates at the sample rate (the hold's delay is then the only lag), which says
//! nothing of the plant. The hysteresis h adds asin(h / a) of lag, a the output's oscillation
//! amplitude, so the oscillation sits where the plant's phase is -180 deg + asin(h / a). The
//! probe chooses h, test after test, until that phase is within 15 deg of -120 deg: a point
//! near the crossover of a loop with 60 deg of phase margin, where a proportional gain alone
//! would have a phase margin of 60 deg.

#include <complex>
#include <functional>
#include <numbers>

#include "uslc/experiment/step_experiment.hpp"

namespace uslc {

struct RelayProbe {
  double frequency = 0.0;         //!< w of the oscillation [rad/s]
  std::complex<double> point;     //!< the plant's frequency response G(jw)
  double relay_amplitude = 0.0;   //!< d
  double hysteresis = 0.0;        //!< h of the test the point was read from
  double output_amplitude = 0.0;  //!< a: half the output's peak-to-peak over the periods read
  int experiments = 0;            //!< relay tests run
  StepResponse response;          //!< the test the point was read from
  double half_period() const noexcept { return std::numbers::pi / frequency; }  //!< [s]
};

struct RelayProbeOptions {
  double amplitude = 1.0;     //!< the relay's d [input units]
  double first_window = 1.0;  //!< [s]
  int samples = 2000;         //!< per test
  int max_experiments = 12;
  double target_phase_deg = -120.0;   //!< the phase of the point sought ...
  double phase_tolerance_deg = 15.0;  //!< ... within this
  //! Throws std::invalid_argument naming the bad value.
  void validate() const;
};

//! Runs one relay test under the settings given (relay_amplitude, relay_hysteresis, window and
//! sample time set by the probe; the reference stays at 0).
using RelayRunner = std::function<StepResponse(const ExperimentSettings&)>;

//! Relay tests until one oscillates steadily (at least 4 whole periods in the window's second
//! half, at least 16 samples a period, a hysteresis of at least 3 noise stds of its y,
//! estimate_noise_std: below it the noise switches the relay) with its phase within the
//! tolerance; where the search ends without one (the phase peaks short of the target, or the
//! tests are lost), the test nearest the target if within twice the tolerance. G(jw) is the ratio
//! of the first harmonics of y and u over the whole periods read, divided by the hold's
//! (1 - exp(-jw ts)) / (jw ts), so it is the continuous plant's. Throws std::runtime_error
//! saying why when a test is stopped at a bound or diverges (the relay cannot hold the plant:
//! wrong sign or too little authority), or no test within max_experiments gives such a point.
RelayProbe probe_relay(const RelayRunner& run, const RelayProbeOptions& options);

}  // namespace uslc
