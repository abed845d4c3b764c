#pragma once
//! Runs a tuning case end to end: builds the plant, controller and experiment of the case, runs
//! the chosen method (the uslc tuner or a baseline) through a simulated Environment, applies the
//! case's plant changes, and returns the result with every setting used (for reports).

#include <cstdint>
#include <filesystem>
#include <functional>
#include <optional>
#include <utility>
#include <vector>

#include "uslc/policy/policy.hpp"
#include "uslc/tuning/case_file.hpp"
#include "uslc/tuning/process_environment.hpp"
#include "uslc/tuning/tuner.hpp"

namespace uslc {

struct RunCaseOptions {
  std::optional<LearningMethod> method;  //!< overrides [learning] method
  //! Overrides [plant] seed and [experiment] noise_seed (the uncertainty draw and the noise).
  std::optional<std::uint64_t> seed;
  std::optional<std::uint64_t> noise_seed;  //!< overrides [experiment] noise_seed (and seed's)
  //! The policy of method uslc: a loaded one if set (copied per run, so one options object may
  //! serve several threads), else loaded from policy_path, else from the case's [learning]
  //! policy as written, found by find_data_file (the working directory, then the installed or
  //! source tree's data folder: tuning/data_files.hpp). Unused by the baselines.
  std::optional<Policy> policy;
  std::filesystem::path policy_path;
  CycleCallback on_cycle;                           //!< after every experiment (progress)
  std::function<void(const Plant&)> on_plant_change;  //!< after a [morphing] change is applied
  //! Changes the tuner settings made from the case before the run (e.g. a benchmark turning
  //! the early stops off); CaseRun::tuner holds the result.
  std::function<void(TunerSettings&)> adjust_tuner;
  //! Nelder-Mead and BOBYQA: restarts from their best when they converge before the budget
  //! (BlackBoxOptions::restarts; -1 until the budget is spent).
  int black_box_restarts = 0;
  //! Run the experiments in this external program (docs/PROTOCOL.md) instead of simulating the
  //! case's [plant]; the case's controller, experiment, target and learning settings still
  //! apply. A case with [morphing] is refused (a real plant changes by itself).
  std::optional<ProcessOptions> plant_process;
  //! With plant_process: the plant transcript of an interrupted run of the same case
  //! (docs/PROTOCOL.md, "Resuming"). Its answered experiments are served again to the same
  //! requests (one that differs is an error) and the rest run in the peer, whose ids continue
  //! the record's; the peer's log (plant_process->log) starts with the old transcript.
  std::filesystem::path resume;
  //! With resume: called after each cycle in place of on_cycle, with whether its experiment was
  //! replayed (served from the record) rather than run (empty: on_cycle is called).
  std::function<void(const CycleRecord&, bool replayed)> on_resumed_cycle;
};

struct CaseRun {
  TuningCase tuning_case;       //!< the case with the overrides applied
  LearningMethod method = LearningMethod::uslc;
  Plant plant;                  //!< the plant of the first experiment (uncertainty applied)
  PidSettings controller;       //!< with the initial gains
  ExperimentSettings experiment;
  TunerSettings tuner;          //!< cost, threshold, budget (the baselines use the same)
  std::vector<std::pair<int, Plant>> morphing;  //!< plant changes as (at_experiment, plant)
  TuningResult result;
  //! False when the experiments ran in a plant process: `plant` is then only the case's
  //! nominal model, not what was tuned (no model-based figures).
  bool simulated = true;
  //! Resumed: the first cycles of the history, whose experiments were served from the record.
  int replayed_cycles = 0;
};

//! The tuner settings of a case: cycles, threshold, alpha, indicators and cost; with [morphing],
//! monitoring until the last change has been learned.
TunerSettings make_tuner_settings(const TuningCase& tuning_case);

//! Runs the case's method (or options.method) in an environment of the caller's own (a simulator
//! or driver in the same process, e.g. a Python function), from the case's initial gains with its
//! tuner settings; the case's [plant] is not used (it may be absent, see case_table.hpp). The
//! environment should run the case's make_experiment and make_controller settings. Refuses a
//! case with [morphing] and options.plant_process (std::invalid_argument). Exceptions of the
//! environment's run() propagate.
TuningResult run_case_in(Environment& environment, const TuningCase& tuning_case,
                         const RunCaseOptions& options = {});

//! Runs the case. Throws std::invalid_argument for an invalid case or option and
//! std::runtime_error for a policy file that cannot be loaded (naming it).
CaseRun run_case(const TuningCase& tuning_case, const RunCaseOptions& options = {});

}  // namespace uslc
