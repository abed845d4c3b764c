#pragma once
//! What `uslc tune --json` prints and uslc.tune returns, one function for both: the tuner's
//! result (tuning_json) with the engineer's summary and, for a case derived from an open-loop
//! probe (`--plant TF`), the probe.

#include <nlohmann/json.hpp>

#include "uslc/analysis/open_loop_probe.hpp"
#include "uslc/methods/summary_margins.hpp"

namespace uslc {

//! {"gains": {"parallel": {"kp", "ki", "kd", "n"}, "standard": {"kp", "ti", "td", "tf"}},
//!  "verified", "overshoot" [%], "rise_time", "settling_time" [s], "peak_abs_u",
//!  "ms_estimate" (from the verified response), "margins": {loop_margins' keys} or null,
//!  "margins_model", "margins_why_none" (with no margins)}; undefined numbers are null.
nlohmann::json summary_json(const TuningResult& result, const SummaryMargins& margins);

//! {"integrating", "gain", "time_scale", "experiments", "window"}
nlohmann::json probe_json(const OpenLoopProbe& probe);

//! tuning_json(result, replayed_cycles) with "summary" and, given a probe, "probe" and
//! "experiments_with_probe" (the run's and the probe's).
nlohmann::json run_json(const TuningResult& result, const SummaryMargins& margins,
                        const OpenLoopProbe* probe = nullptr, int replayed_cycles = 0);

}  // namespace uslc
