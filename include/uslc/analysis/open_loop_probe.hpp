#pragma once
//! The first experiment on a plant nobody has described: an open-loop step, whose window grows
//! until the response settles, gives the plant's gain, sign and time scale (the average
//! residence time). From these the case of `uslc tune --plant` follows (methods/plant_case.hpp),
//! by the rule the benchmark batch's cases were written with (docs/BENCHMARKS.md).
//!
//! Why an open-loop step and not a relay test: it needs no controller and no gain guess, it is
//! the experiment every uslc environment (a simulation, a plant process) already runs, its
//! amplitude bounds the input exactly, and the time scale comes from an integral of the
//! response (robust to noise) rather than from a period. A relay needs the sign and a
//! hysteresis chosen for the noise first. Its limit: an open-loop unstable plant cannot be
//! probed this way (OpenLoopUnstable); a relay test gives its start (analysis/relay_probe.hpp).

#include <functional>
#include <optional>
#include <stdexcept>

#include "uslc/analysis/relay_probe.hpp"
#include "uslc/experiment/step_experiment.hpp"

namespace uslc {

struct OpenLoopProbe {
  bool integrating = false;  //!< the response ramps: a pole at the origin
  //! Self-regulating: K = y(inf)/A. Integrating: Kv = slope/A [1/s], its velocity gain.
  double gain = 0.0;
  //! T [s]: self-regulating, the average residence time, the integral of 1 - y/y(inf); integrating,
  //! the ramp's lag (where its asymptote crosses 0) plus 1/Kv, as the batch's cases define it.
  double time_scale = 0.0;
  int experiments = 0;  //!< open-loop steps run
  double window = 0.0;  //!< the last step's window [s]
  StepResponse response;  //!< the step gain and time scale were read from
  //! Set for an open-loop unstable plant: the relay test that gave its closed-loop start
  //! (analysis/relay_probe.hpp); gain and time_scale are then NaN, the open-loop steps that
  //! showed the instability counted in `experiments`, and `response` the last of them.
  std::optional<RelayProbe> relay;
};

//! What probe_open_loop throws for a response that grows ever faster: the plant is open-loop
//! unstable, and a closed-loop start (a relay test) is its way in.
struct OpenLoopUnstable : std::runtime_error {
  OpenLoopUnstable(const std::string& what, int experiments_run, StepResponse last)
      : std::runtime_error(what), experiments(experiments_run), response(std::move(last)) {}
  int experiments;
  StepResponse response;
};

struct OpenLoopProbeOptions {
  double amplitude = 1.0;     //!< the input step
  double first_window = 1.0;  //!< [s]; each window that is too short is followed by one 4 x longer
  int samples = 2000;         //!< per window
  int max_experiments = 8;    //!< 1 s to 16,384 s with the defaults
  //! Throws std::invalid_argument naming the bad value.
  void validate() const;
};

//! Runs one open-loop step under the settings given (open_loop set, window and sample time
//! chosen by the probe).
using OpenLoopRunner = std::function<StepResponse(const ExperimentSettings&)>;

//! Steps the plant open loop, window after window, until the response settles (within 2 % of
//! its end over the last 30 % of the window) or ramps (a constant slope over that tail, on two
//! windows in a row with slopes within 5 %, the second at least 15 T long: a slow unstable pole
//! looks like a ramp on short ones), then
//! once more on a window of 15 T when the last one was much longer than that (the samples
//! resolve the response). Throws std::runtime_error saying why when no window up to the last
//! shows either: the response diverged or grows ever faster (open-loop unstable), or it never
//! moved; and when a step was stopped at an output bound (`aborted`: the runner's bounds).
//! OpenLoopUnstable (a runtime_error) where the steps grew ever faster or diverged.
OpenLoopProbe probe_open_loop(const OpenLoopRunner& run, const OpenLoopProbeOptions& options);

}  // namespace uslc
