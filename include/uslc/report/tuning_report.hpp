#pragma once
//! Reports of a tuning run: JSON, CSV, figures (gnuplot SVG) and an HTML page.

#include <filesystem>
#include <optional>
#include <string>

#include <nlohmann/json.hpp>

#include "uslc/tuning/tuner.hpp"

namespace uslc {

//! {"converged", "stop_reason", "cycles", "experiments", "initial": {"gains", "cost",
//! "indicators"}, "best": {...}, "max_overshoot_during_learning", "relearn_events",
//! "verification": {..., "ms_estimate", "margins", "identified_model"}, "history": [{"cycle",
//! "phase", "gains", "cost", "best_cost", "accepted", "diverged", "predicted", "step", "next",
//! "replayed", "indicators"}]}; indicators have the shape of `uslc step --json`. The first
//! replayed_cycles of the history are marked replayed (served from a resumed run's record).
nlohmann::json tuning_json(const TuningResult& result, int replayed_cycles = 0);

//! One entry of tuning_json's "history" (what uslc.tune's on_cycle receives).
nlohmann::json cycle_json(const CycleRecord& cycle, bool replayed = false);

//! cycle,phase,kp,ki,kd,cost,best_cost,accepted,diverged,overshoot,rise_time,settling_time,
//! paper_overshoot,paper_error,paper_rise_time,paper_settling_time,d1,d2,d3,step
std::string cycles_csv(const TuningResult& result);

//! experiment,t,r,y,u (every sample of every experiment)
std::string responses_csv(const TuningResult& result);

struct ReportOptions {
  std::string title = "uslc tune";
  //! Cost surface over (Kp, Kd) at the best Ki, with the learning path: needs the plant's model.
  bool cost_surface = true;
  int surface_points = 21;  //!< grid points per axis
  std::optional<Plant> model;
  PidSettings controller;          //!< limits and N for the surface experiments
  ExperimentSettings experiment;   //!< settings of the surface experiments
  TunerSettings tuner;             //!< cost definition for the surface
  int replayed_cycles = 0;         //!< of a resumed run: report.json marks them (tuning_json)
};

//! Writes the report folder dir whole or not at all: cycles.csv, responses.csv, report.json,
//! responses/, the figures (responses.svg, cost.svg, delta.svg, gains.svg and, with a model,
//! surface.svg) and index.html are built in a fresh temporary sibling folder that then replaces
//! dir (StagedFolder, uslc/io/files.hpp): no file of an earlier report stays, and on an error no
//! part of the new one. Throws std::runtime_error naming the file that failed (gnuplot missing
//! included). The title is plain text in the figures and the page, whatever it holds.
void write_tuning_report(const std::filesystem::path& dir, const TuningResult& result,
                         const ReportOptions& options);

//! The same files, written into folder: a fresh folder the caller owns (a StagedFolder's
//! path(), where fixed names are safe) and commits.
void write_tuning_report_files(const std::filesystem::path& folder, const TuningResult& result,
                               const ReportOptions& options);

}  // namespace uslc
