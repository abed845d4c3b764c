#pragma once
//! Where the tuner's experiments run: one interface, a simulated plant or an external process.

#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "uslc/experiment/step_experiment.hpp"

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
  int experiments() const { return experiments_; }

 protected:
  int experiments_ = 0;  //!< incremented by every run()
};

//! A simulated plant (with its uncertainty already applied). Measurement noise, if any, gets a
//! fresh seed per experiment (settings.noise_seed + experiment index): repeatable runs.
class SimulatedEnvironment : public Environment {
 public:
  //! Throws std::invalid_argument on invalid settings.
  SimulatedEnvironment(Plant plant, PidSettings controller, ExperimentSettings settings);
  StepResponse run(const PidGains& gains) override;
  const ExperimentSettings& settings() const override { return settings_; }
  const PidSettings& controller() const override { return controller_; }
  //! The plant of the next experiment (reports only: the tuner sees the responses alone).
  const Plant& plant() const { return plant_; }
  std::string describe() const override;
  //! Replaces the plant from the next experiment on (a plant change during operation).
  void set_plant(Plant plant) { plant_ = std::move(plant); }

 private:
  Plant plant_;
  PidSettings controller_;
  ExperimentSettings settings_;
};

}  // namespace uslc
