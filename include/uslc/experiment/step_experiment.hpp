#pragma once
//! The closed-loop step experiment: unit negative feedback, PID, reference step of amplitude r.

#include <cstdint>
#include <limits>
#include <optional>
#include <vector>

#include "uslc/control/pid.hpp"
#include "uslc/metrics/sampled_response.hpp"
#include "uslc/plant/plant.hpp"

namespace uslc {

enum class ControllerMode {
  continuous,  //!< analog PID; with an LTI plant the loop is simulated exactly at the samples
  discrete     //!< digital PID (DiscretePid) at the sample time, plant under ZOH
};

struct ExperimentSettings {
  double amplitude = 1.0;       //!< reference step r (for --open-loop: the input step)
  double t0 = 0.0;              //!< step time [s], on the sample grid
  double duration = 10.0;       //!< window [s]; samples at k*sample_time for k = 0..duration/ts
  double sample_time = 0.01;    //!< [s]
  ControllerMode mode = ControllerMode::continuous;
  bool open_loop = false;       //!< the plant alone, driven by the input step (step_info(G))
  //! > 0: a relay-feedback test (control/relay.hpp) in place of the PID: a relay of this
  //! amplitude [input units] about u = 0, sampled, closing the loop on the reference step
  //! (amplitude may be 0: an oscillation about the operating point). Not with open_loop.
  double relay_amplitude = 0.0;
  double relay_hysteresis = 0.0;  //!< the relay's hysteresis h [output units], >= 0
  double noise_std = 0.0;       //!< measurement noise, Gaussian, held over each sample
  std::uint64_t noise_seed = 0; //!< seed of the noise sequence
  //! > 0: the noise is coloured, first-order low-pass with this time constant [s] and the same
  //! std (an AR(1) sequence at the samples); 0: white.
  double noise_time = 0.0;
  double drift = 0.0;           //!< sensor drift added to y: this much per second from t = 0
  //! Sensor resolution [output units]: each measured sample rounded to a multiple of it, after
  //! the noise and drift (0: none). In a continuous loop the error of the sample is held until
  //! the next one, as the noise is: exact at the samples.
  double quantum = 0.0;
  double disturbance = 0.0;     //!< output step disturbance added to y from disturbance_time
  double disturbance_time = std::numeric_limits<double>::infinity();  //!< [s]
  double actuator_min = -std::numeric_limits<double>::infinity();  //!< plant-side saturation
  double actuator_max = std::numeric_limits<double>::infinity();   //!< (the PID does not know it)
  double divergence_limit = 1e6;  //!< abort once |y| > limit * max(1, |r|) or y is not finite
  OdeTolerance tolerance;         //!< for nonlinear or non-LTI loops
  //! Throws std::invalid_argument naming the bad value.
  void validate() const;
};

//! Sampled closed-loop response. y is the measured output (noise and disturbance included).
struct StepResponse {
  std::vector<double> t, r, y, u, e;  //!< u: controller output after saturation, at the sample
  bool diverged = false;              //!< stopped early: arrays end at the diverging sample
  //! stopped at a safety bound (tuning/safety.hpp): the arrays end where the crossing was
  //! confirmed; diverged too when the loop was unstable
  bool aborted = false;
  double duration = 0.0;              //!< the requested window [s]
  double t0 = 0.0;                    //!< step time [s]
  double amplitude = 1.0;             //!< reference step

  //! The response as the indicators read it (views of the buffers above).
  SampledResponse sampled() const noexcept { return {t, y, u, t0, amplitude, duration, diverged}; }
};

//! Runs one experiment. Closed-loop experiments need a strictly proper plant.
//! Throws std::invalid_argument on invalid settings or plant/controller combinations.
StepResponse run_step_experiment(const Plant& plant, const PidSettings& pid,
                                 const ExperimentSettings& settings);

//! The same into a response whose buffers are reused (no allocation once they are large enough):
//! the form for loops that run many experiments.
void run_step_experiment(const Plant& plant, const PidSettings& pid,
                         const ExperimentSettings& settings, StepResponse& out);

//! The final value of the response where the model decides it: the LTI loop's (or, open loop,
//! the plant's) DC gain times the amplitude, NaN when that loop is unstable; nullopt where it
//! does not (a nonlinear plant, a discrete controller, a delayed closed loop): the indicators
//! then take the final sample. What `uslc step` and uslc.step measure against.
std::optional<double> known_steady_state(const Plant& plant, const PidSettings& pid,
                                         const ExperimentSettings& settings);

//! The continuous closed loop with an LTI plant and no delay as one state space:
//! inputs [r, w] (w adds to the measured output), outputs [y_measured, u].
StateSpace closed_loop_state_space(const StateSpace& plant, const PidSettings& pid);

}  // namespace uslc
