#pragma once
//! Safety constraints, kept apart from the cost (SafeOpt's separation): what an experiment may
//! do whatever its J. Every experiment is checked against them and recorded safe or unsafe; an
//! unsafe one never becomes the best (Incumbent), and a simulated one is aborted where it
//! crosses a bound (docs/TUNING.md, "Safety constraints").

#include <limits>
#include <string>

#include "uslc/experiment/step_experiment.hpp"
#include "uslc/metrics/evaluation.hpp"
#include "uslc/safety/experiment_bounds.hpp"

namespace uslc {

//! As set (case table [safety]); 0 or an infinite bound means "the default".
struct SafetyConstraints {
  //! Largest standard overshoot, a fraction of the step. 0: max(the initial loop's, 0.3).
  double max_overshoot = 0.0;
  double y_min = -std::numeric_limits<double>::infinity();  //!< output bounds (absolute)
  double y_max = std::numeric_limits<double>::infinity();
  //! Largest |u|. 0: the controller's or actuator's limits where both sides are finite, else
  //! 10 x the initial loop's peak |u|.
  double max_abs_u = 0.0;
  //! A bound is crossed only when this many samples in a row lie past it (noise alone does not
  //! abort or mark an experiment unsafe).
  int persistence = kDefaultBoundPersistence;
  //! Throws std::invalid_argument naming the bad value.
  void validate() const;
};

//! The constraints in force: the defaults resolved from the initial experiment.
struct SafetyLimits {
  double max_overshoot = kDefaultMaxOvershoot;  //!< fraction
  double y_min = -std::numeric_limits<double>::infinity();
  double y_max = std::numeric_limits<double>::infinity();
  double max_abs_u = std::numeric_limits<double>::infinity();
  int persistence = kDefaultBoundPersistence;
  bool resolved = false;  //!< set by resolve_safety
};

//! The largest |u| of a response (0 for an empty one).
double peak_abs_u(const StepResponse& response);

//! The constraints with their defaults taken from the initial experiment (its response, its
//! evaluation) and the loop's limits.
SafetyLimits resolve_safety(const SafetyConstraints& constraints, const StepResponse& initial,
                            const StepEvaluation& initial_evaluation, const PidSettings& controller,
                            const ExperimentSettings& experiment);

//! The first sample from which y or u lies past a bound for `persistence` samples in a row
//! (the sample where the crossing began), or the response's length when none does.
std::size_t first_crossing(const StepResponse& response, const SafetyLimits& limits);

//! Stops a response where it crossed a bound for `persistence` samples: its arrays end at the
//! sample that confirmed the crossing, and it is marked aborted. What a simulated experiment
//! does and a protocol 2 peer does (docs/PROTOCOL.md). Returns false, leaving it alone, when
//! no bound is crossed persistently.
bool abort_at_crossing(StepResponse& response, const SafetyLimits& limits);

//! Whether the last `persistence` samples all lie past a bound: where an aborted response ends.
bool ends_past_a_bound(const StepResponse& response, const SafetyLimits& limits);

//! Why a response breaks the limits ("diverged", "overshoot 45.2% > 30%", "|u| 2701 > 270 at
//! t = 0.01"), or "" when it is safe. A denoised overshoot breaks its limit only by more than
//! 3 of its standard errors (StepEvaluation::paper_std).
std::string safety_violation(const StepResponse& response, const StepEvaluation& evaluation,
                             const SafetyLimits& limits);

}  // namespace uslc
