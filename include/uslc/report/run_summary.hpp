#pragma once
//! What `uslc tune --json` prints and uslc.tune returns, one function for both: the tuner's
//! result (tuning_json) with the engineer's summary and, for a case derived from an open-loop
//! probe (`--plant TF`), the probe.

#include <nlohmann/json.hpp>

#include <cmath>
#include <string>

#include "uslc/analysis/open_loop_probe.hpp"
#include "uslc/methods/summary_margins.hpp"
#include "uslc/tuning/case_file.hpp"

namespace uslc {

//! {"gains": {"parallel": {"kp", "ki", "kd", "n"}, "standard": {"kp", "ti", "td", "tf"}},
//!  "verified", "overshoot" [%], "rise_time", "settling_time" [s], "peak_abs_u",
//!  "ms_estimate" (from the verified response), "margins": {loop_margins' keys} or null,
//!  "margins_model", "margins_why_none" (with no margins)}; undefined numbers are null.
nlohmann::json summary_json(const TuningResult& result, const SummaryMargins& margins);

//! {"integrating", "gain", "time_scale", "experiments", "window"}
nlohmann::json probe_json(const OpenLoopProbe& probe);

//! The learned loop against the limits of a spec (`uslc tune --plant --spec`, the flags that
//! change it; a case's [learning] overshoot_limit and max_sensitivity): verified, the verified
//! standard overshoot within the limit, and Ms (on the summary's model, else estimated from the
//! verified response) within its limit.
struct SpecCheck {
  bool met = false;
  std::string why;  //!< what missed, "" when met
  double overshoot_percent = NAN, max_overshoot_percent = NAN;
  double ms = NAN, max_sensitivity = NAN;
};
SpecCheck check_spec(const TuningResult& result, const SummaryMargins& margins,
                     const CaseLearning& limits);

//! A case derived from a probe (`--plant`, `--plant-process`, uslc.case_for_plant): the probe
//! and the limits its spec set.
struct ProbedCase {
  const OpenLoopProbe& probe;
  const CaseLearning& limits;
};

//! tuning_json(result, replayed_cycles) with "summary" and, for a probed case, "probe",
//! "experiments_with_probe" (the run's and the probe's) and "spec" (check_spec: "met", "why",
//! "overshoot", "max_overshoot" [%], "ms", "max_sensitivity").
nlohmann::json run_json(const TuningResult& result, const SummaryMargins& margins,
                        const ProbedCase* probed = nullptr, int replayed_cycles = 0);

}  // namespace uslc
