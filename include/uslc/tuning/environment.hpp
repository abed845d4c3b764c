#pragma once
//! Where the tuner's experiments run: one interface, a simulated plant or an external process.

#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "uslc/experiment/step_experiment.hpp"
#include "uslc/tuning/safety.hpp"

namespace uslc {

//! Runs a step experiment with the given gains and returns the sampled response.
class Environment {
 public:
  virtual ~Environment() = default;
  //! One experiment. Throws std::runtime_error when the environment itself fails (a crashed or
  //! hung peer), never for a bad response: a diverging response is returned as such.
  virtual StepResponse run(const PidGains& gains) = 0;
  //! The experiment settings (amplitude, window, sample time) the responses follow.
  virtual const ExperimentSettings& settings() const = 0;
  //! The PID settings other than the gains (limits, setpoint weights, anti-windup).
  virtual const PidSettings& controller() const = 0;
  virtual std::string describe() const = 0;
  //! One experiment on a longer window (the verification); an environment whose window cannot
  //! change runs its own (the response's duration says which).
  virtual StepResponse run_window(const PidGains& gains, double duration) {
    (void)duration;
    return run(gains);
  }
  //! The bounds within which the following experiments must stay: one that crosses them
  //! persistently is stopped there (StepResponse::aborted), where the environment can stop it.
  //! This one cannot: its experiments run whole, and the tuner marks them unsafe afterwards.
  virtual void set_abort_limits(const SafetyLimits& limits) { (void)limits; }
  int experiments() const { return experiments_; }

 protected:
  int experiments_ = 0;  //!< incremented by every run()
};

//! The number of samples an experiment of `settings` asks for (t0 to duration, both included).
std::size_t requested_samples(const ExperimentSettings& settings);

//! Completes a response measured outside uslc (a plant process, a Python function): `response`
//! holds t, y, u and perhaps diverged. Checks that t, y and u have one length, t is finite and
//! strictly increasing and spans the step t0, that there are 2 samples at least and no more
//! than requested_samples(), and throws std::invalid_argument naming the
//! problem ("t is not strictly increasing at t[3]"). Then, as run_step_experiment decides
//! divergence, cuts the arrays at the first sample where y or u is not finite or
//! |y| > divergence_limit * max(1, |amplitude|) (marking it diverged), and fills r (the step
//! from t0 on), e = r - y, duration, t0 and amplitude from the settings.
void complete_external_response(StepResponse& response, const ExperimentSettings& settings);

//! Stops a simulated response where it crossed a bound (abort_at_crossing), as a rig told the
//! bounds would stop itself; an aborted response counts as diverged when the loop was unstable
//! (the whole window diverged, or the LTI loop's poles). SimulatedEnvironment and the example
//! plant peer (protocol 2) abort with it.
void abort_at_bound(StepResponse& response, const SafetyLimits& limits, const Plant& plant,
                    const PidSettings& pid, const ExperimentSettings& settings);

//! A simulated plant (with its uncertainty already applied). Measurement noise, if any, gets a
//! fresh seed per experiment (settings.noise_seed + experiment index): repeatable runs.
class SimulatedEnvironment : public Environment {
 public:
  //! Throws std::invalid_argument on invalid settings.
  SimulatedEnvironment(Plant plant, PidSettings controller, ExperimentSettings settings);
  StepResponse run(const PidGains& gains) override;
  StepResponse run_window(const PidGains& gains, double duration) override;
  const ExperimentSettings& settings() const override { return settings_; }
  const PidSettings& controller() const override { return controller_; }
  //! The plant of the next experiment (reports only: the tuner sees the responses alone).
  const Plant& plant() const { return plant_; }
  std::string describe() const override;
  //! Replaces the plant from the next experiment on (a plant change during operation).
  void set_plant(Plant plant) { plant_ = std::move(plant); }
  //! From now on an experiment stops where y or u crosses a bound persistently.
  void set_abort_limits(const SafetyLimits& limits) override { abort_ = limits; }

 private:
  std::optional<SafetyLimits> abort_;
  Plant plant_;
  PidSettings controller_;
  ExperimentSettings settings_;
};

}  // namespace uslc
