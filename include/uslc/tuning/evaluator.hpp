#pragma once
//! The evaluator of Algorithm 1: a response becomes a Trial, ranked by one merit rule.

#include <cmath>
#include <optional>

#include "uslc/metrics/sensitivity.hpp"
#include "uslc/tuning/environment.hpp"
#include "uslc/tuning/safety.hpp"
#include "uslc/tuning/trial.hpp"

namespace uslc {

struct TunerSettings;

//! The merit of a too sensitive candidate is at least this: behind every robust one, whose cost
//! stays below it.
inline constexpr double kTooSensitive = 1e3;
//! An unsafe candidate's merit is this plus its own: behind every safe one.
inline constexpr double kUnsafe = 1e7;

class Evaluator {
 public:
  //! Reads the responses of this environment (its controller's limits and setpoint weights for
  //! the sensitivity estimate) under the settings' cost and robustness limit. With estimate_ms
  //! every response's Ms is estimated even where the settings check none (max_sensitivity 0):
  //! the verification reports it.
  Evaluator(const Environment& environment, const TunerSettings& settings,
            bool estimate_ms = false);
  //! It keeps a reference to the settings: a temporary would dangle (ASan caught one).
  Evaluator(const Environment& environment, TunerSettings&& settings, bool estimate_ms = false) = delete;

  //! The response of an experiment with these gains, evaluated: J, the Ms excess, the merit and
  //! the residual model's sample.
  Trial evaluate(const StepResponse& response, const PidGains& gains) const;

  //! The one rule: a robust candidate (no Ms excess) is ranked by its cost; a too sensitive one
  //! behind every robust one, by its excess.
  static double merit(double cost, double ms_excess) {
    return ms_excess > 0.0 ? kTooSensitive * (1.0 + ms_excess) : cost;
  }

  //! How far a response's standard overshoot (step_info's %) exceeds a limit (a fraction,
  //! TunerSettings::overshoot_limit; infinite: none), as a fraction of the step; merit() ranks
  //! it as an Ms excess. Not finite (no steady state): no excess, the cost judges that response.
  static double overshoot_excess(double overshoot_percent, double limit) {
    const double over = overshoot_percent / 100.0 - limit;
    return std::isfinite(over) && over > 0.0 ? over : 0.0;
  }

  //! Checks a trial against the safety limits: an unsafe one (a broken constraint, or
  //! diverged) ranks behind every safe one, by its own merit.
  static void judge_safety(Trial& trial, const StepResponse& response, const SafetyLimits& limits);

  //! What a strategy is told of gains the safety filter refused (not run): unsafe, behind
  //! every experiment that ran (merit 2 kUnsafe), and no residual sample to fit.
  static Trial refused(const PidGains& gains, std::string reason);

 private:
  const TunerSettings& settings_;
  PidSettings controller_;  //!< its setpoint weights, for the sensitivity estimate
  std::optional<SensitivityOptions> sensitivity_;
};

}  // namespace uslc
