#pragma once
//! The parts of `uslc tune` beyond the run itself: the case derived from `--plant TF` (a first
//! open-loop experiment and a spec, methods/plant_case.hpp) and the summary an engineer types
//! into a drive or PLC (the gains in both forms, the verified indicators, the margins).

#include <optional>
#include <string>

#include "uslc/analysis/loop_margins.hpp"
#include "uslc/analysis/open_loop_probe.hpp"
#include "uslc/methods/case_runner.hpp"
#include "uslc/methods/summary_margins.hpp"
#include "uslc/report/run_summary.hpp"
#include "uslc/tuning/process_environment.hpp"

namespace uslc::cli {

//! The flags of `uslc tune --plant`, as given (unset ones keep the spec's or the rule's values).
struct PlantFlags {
  std::string transfer_function;
  std::optional<std::string> spec;
  std::optional<double> max_overshoot_percent;
  std::optional<double> max_sensitivity;
  std::optional<double> u_min, u_max;
  std::optional<double> y_min, y_max;  //!< output bounds: the probe stops there, and [safety]
  std::optional<double> amplitude;
  std::optional<std::string> mode;
  std::optional<double> ts;
};

struct PlantCase {
  TuningCase tuning_case;  //!< read back from its own TOML: what --print-case prints
  std::string toml;
  OpenLoopProbe probe;
};

//! Checks the flags that need no experiment (UsageError naming them), probes the plant open
//! loop in simulation, derives the case and applies the flags. A plant the probe refuses (open-
//! loop unstable, never moved, negative gain) or a setpoint the limits cannot hold at rest is a
//! UsageError saying why and what to do.
PlantCase derive_plant_case(const PlantFlags& flags);

//! The same for a plant process with no case file (`uslc tune --plant-process CMD`): the probe's
//! open-loop steps run in the peer (protocol 2's experiment type, no controller; the peer is left
//! at input 0, zero gains), and the case's [plant] is the model fitted to the probe's step, the
//! report's nominal model only: the tune runs in the process too. The peer's failures propagate
//! as they are; what the probe refuses is a UsageError, as for --plant.
PlantCase derive_process_case(const PlantFlags& flags, ProcessOptions peer);

//! "  spec: met (...)" or "  spec: MISSED: ..." (report/run_summary.hpp, check_spec).
std::string spec_line(const SpecCheck& check);

//! The line that says what the first experiments found, and the experiments in all.
std::string probe_line(const OpenLoopProbe& probe, int tuning_experiments);

//! The summary lines (4 significant digits): the learned gains in parallel and standard form,
//! each named, then the margins and the model they are on (summary_margins,
//! methods/summary_margins.hpp; `--json`'s summary: report/run_summary.hpp).
void print_engineer_summary(const CaseRun& run, const SummaryMargins& margins);

}  // namespace uslc::cli
