#pragma once
//! The case of `uslc tune --plant TF`: everything a case file would say, derived from a first
//! open-loop experiment (analysis/open_loop_probe.hpp) and a spec, so that a newcomer needs
//! nothing but the plant. The rule is the benchmark batch's (docs/BENCHMARKS.md, written by
//! scripts/ah-cases), whose targets are relative to the plant's own time scale T:
//!   window 15 T, 1500 samples; paper indicators, relative cost scale; error 1 %, first reach of
//!   y* within 1.5 T, of 95 % within T; sluggish initial gains Kp = 0.3/K, Ki = 2 Kp/T,
//!   Kd = 0.1 Kp T, N = 20/T;
//! and the spec sets the overshoot target and the Ms limit. An open-loop unstable plant, probed
//! by a relay test instead (analysis/relay_probe.hpp), gets T = pi/w, w the relay's frequency,
//! and its start from the relay's point (a PID crossing over there with 60 deg phase margin).

#include <optional>
#include <string>
#include <string_view>

#include "uslc/analysis/open_loop_probe.hpp"
#include "uslc/tuning/case_file.hpp"
#include "uslc/tuning/safety.hpp"

namespace uslc {

//! What each trades: robust gives up speed for margins (Ms <= 1.4: gain margin >= 3.5, phase
//! margin >= 41 deg), fast the reverse (Ms <= 2: gain margin >= 2, phase margin >= 29 deg).
enum class TuningSpec { robust, balanced, fast };

struct SpecLimits {
  double max_sensitivity = 0.0;  //!< Ms
  double max_overshoot = 0.0;    //!< a fraction of the step
};

SpecLimits spec_limits(TuningSpec spec);  //!< robust 1.4, 2 %; balanced 1.6, 5 %; fast 2.0, 10 %
std::string_view to_string(TuningSpec spec);
std::optional<TuningSpec> parse_tuning_spec(std::string_view name);

//! The case for a plant given as a transfer function (kept as written in [plant]), probed by
//! `probe`, under `spec`; the experiment's amplitude is `amplitude`. Throws
//! std::invalid_argument for a plant with a negative gain (uslc tunes positive gains: negate the
//! plant's input or output) or a probe that is not finite.
TuningCase case_for_plant(const std::string& transfer_function, const OpenLoopProbe& probe,
                          TuningSpec spec, double amplitude = 1.0);

//! The low-order model fitted to the probe's own step (identify_model): what the derived start
//! is checked on, and the [plant] of a case derived from a plant process (the report's nominal
//! model; the experiments run in the process). nullopt without a usable step or fit. Of a
//! relay-probed plant (probe.relay), the first-order b/(s - a) through the relay's point.
std::optional<TransferFunction> probe_model(const OpenLoopProbe& probe);

//! The case as a TOML case file (docs/CASES.md) that parse_case reads back to the same case:
//! what `--print-case` prints, to be saved and edited. Of the keys the rule leaves at their
//! defaults, it writes those `uslc tune --plant`'s flags set: [controller] mode, u_min, u_max.
std::string case_toml(const TuningCase& tuning_case);

//! The open-loop probe of a transfer function, simulated: steps of `amplitude` on its input;
//! where they show it open-loop unstable, a relay test of that amplitude gives the closed-loop
//! start instead (OpenLoopProbe::relay). Throws std::runtime_error for what the probes refuse
//! (never moved, a relay that cannot hold the plant).
//! Output bounds (limits.y_min, y_max) stop a step where it crosses them, as a rig told them
//! would (abort_at_bound), and the probe then refuses.
OpenLoopProbe probe_transfer_function(const TransferFunction& plant, double amplitude = 1.0,
                                      const SafetyLimits& limits = {});

//! The probe of a plant the open-loop steps showed unstable (`unstable`, what they threw): relay
//! tests of `amplitude` (probe_relay) run by `run`, counted with those steps.
OpenLoopProbe probe_unstable_plant(const OpenLoopUnstable& unstable, const RelayRunner& run,
                                   double amplitude);

}  // namespace uslc
