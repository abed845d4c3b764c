#pragma once
//! JSON forms of results. NaN and not-reached values become null.

#include <nlohmann/json.hpp>

#include "uslc/analysis/loop_margins.hpp"
#include "uslc/control/pid.hpp"
#include "uslc/metrics/evaluation.hpp"

namespace uslc {

//! {"standard": {...}, "paper": {...}, "iae", "ise", "itae", "itse", "energy", "peak_u", "cost"}:
//! times in seconds, standard overshoot in %, paper overshoot as a fraction.
nlohmann::json to_json(const StepEvaluation& evaluation);

//! {"kp", "ki", "kd", "n"}
nlohmann::json to_json(const PidGains& gains);

//! {"stable", "gain_margin", "gain_margin_db", "phase_crossover", "phase_margin" [deg],
//! "gain_crossover", "delay_margin" [s], "ms", "ms_frequency", "mt"}; frequencies in rad/s. A
//! margin without a crossing (infinite) and its frequency are null.
nlohmann::json to_json(const LoopMargins& margins);

}  // namespace uslc
