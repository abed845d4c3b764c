#include "uslc/tuning/environment.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>

#include "uslc/support/shown_input.hpp"

namespace uslc {

void abort_at_bound(StepResponse& r, const SafetyLimits& limits, const Plant& plant,
                    const PidSettings& pid, const ExperimentSettings& s) {
  if (!abort_at_crossing(r, limits) || r.diverged) return;
  const std::optional<double> final_value = known_steady_state(plant, pid, s);
  r.diverged = final_value && std::isnan(*final_value);
}

std::size_t requested_samples(const ExperimentSettings& s) {
  return static_cast<std::size_t>(std::llround(s.duration / s.sample_time)) + 1;
}

void complete_external_response(StepResponse& out, const ExperimentSettings& s) {
  if (out.t.empty()) throw std::invalid_argument("no samples");
  // The indicators need the step and at least one sample of the response.
  if (out.t.size() == 1) throw std::invalid_argument("1 sample: at least 2 are needed");
  if (const std::size_t asked = requested_samples(s); out.t.size() > asked) {
    throw std::invalid_argument("t has " + std::to_string(out.t.size()) +
                                " samples, more than the " + std::to_string(asked) + " asked for");
  }
  if (out.y.size() != out.t.size() || out.u.size() != out.t.size()) {
    throw std::invalid_argument("t, y and u differ in length (" + std::to_string(out.t.size()) +
                                ", " + std::to_string(out.y.size()) + ", " +
                                std::to_string(out.u.size()) + ")");
  }
  for (std::size_t k = 0; k < out.t.size(); ++k) {
    if (!std::isfinite(out.t[k]))
      throw std::invalid_argument("t[" + std::to_string(k) + "] is not finite");
    if (k > 0 && !(out.t[k] > out.t[k - 1]))
      throw std::invalid_argument("t is not strictly increasing at t[" + std::to_string(k) + "]");
  }
  const double tolerance = 1e-9 * s.sample_time;
  if (out.t.front() > s.t0 + tolerance)
    throw std::invalid_argument("the first sample t = " + shown_number(out.t.front()) +
                                " is after the step t0");
  if (!out.diverged && out.t.back() < s.t0 - tolerance)
    throw std::invalid_argument("the last sample t = " + shown_number(out.t.back()) +
                                " is before the step t0");
  // Divergence as run_step_experiment decides it: the arrays end at the first such sample.
  const double limit = s.divergence_limit * std::max(1.0, std::abs(s.amplitude));
  std::size_t used = out.t.size();
  for (std::size_t k = 0; k < out.t.size(); ++k) {
    if (!(std::abs(out.y[k]) <= limit) || !std::isfinite(out.u[k])) {
      used = k + 1;
      out.diverged = true;
      break;
    }
  }
  out.t.resize(used);
  out.y.resize(used);
  out.u.resize(used);
  out.r.resize(used);
  out.e.resize(used);
  for (std::size_t k = 0; k < used; ++k) {
    out.r[k] = out.t[k] >= s.t0 - tolerance ? s.amplitude : 0.0;
    out.e[k] = out.r[k] - out.y[k];
  }
  out.duration = s.duration;
  out.t0 = s.t0;
  out.amplitude = s.amplitude;
}

SimulatedEnvironment::SimulatedEnvironment(Plant plant, PidSettings controller,
                                           ExperimentSettings settings)
    : plant_(std::move(plant)), controller_(controller), settings_(settings) {
  controller_.validate();
  settings_.validate();
}

StepResponse SimulatedEnvironment::run(const PidGains& gains) {
  PidSettings pid = controller_;
  pid.gains = gains;
  ExperimentSettings s = settings_;
  s.noise_seed = settings_.noise_seed + static_cast<std::uint64_t>(experiments_);
  ++experiments_;
  StepResponse r = run_step_experiment(plant_, pid, s);
  if (abort_) abort_at_bound(r, *abort_, plant_, pid, s);
  return r;
}

StepResponse SimulatedEnvironment::run_window(const PidGains& gains, double duration) {
  const double kept = settings_.duration;
  settings_.duration = duration;
  StepResponse r = run(gains);
  settings_.duration = kept;
  return r;
}

std::string SimulatedEnvironment::describe() const { return "simulated " + plant_.describe(); }

}  // namespace uslc
