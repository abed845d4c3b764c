#pragma once
//! What one cycle of the tuner produces and what a strategy proposes: a Trial is one experiment
//! as the evaluator judged it; a Proposal is the next gains with where they came from.

#include <array>
#include <limits>
#include <string>

#include "uslc/control/pid.hpp"
#include "uslc/metrics/evaluation.hpp"
#include "uslc/tuning/least_squares_refiner.hpp"

namespace uslc {

//! How the next gains were chosen (CycleRecord::move; names at the JSON/CSV edge, to_string).
enum class Move {
  policy,   //!< the policy's line search (PolicyLineSearch)
  explore,  //!< a single-gain probe (CoordinateProbes)
  refine,   //!< a local optimiser's point (ResidualTrustRegion, NloptLocal)
  restart,  //!< a later descent's start (Restart)
  model,    //!< a model proposal (ModelProposals)
  hold,     //!< learning has stopped: the best gains, for monitoring
  grow,     //!< the best again, on a longer window: it had not settled in this one
  // The baselines' experiments (baselines/*), each named by its method.
  nelder_mead,
  bobyqa,
  random,
  step_test,
  ziegler_nichols,
  simc,
  amigo,
  mrac,
};

//! Which local optimiser made a Move::refine (CycleRecord::refiner).
enum class Refiner { none, least_squares, nelder_mead, bobyqa };

//! One experiment, evaluated.
struct Trial {
  PidGains gains;
  StepEvaluation evaluation;
  bool diverged = false;
  double cost = 0.0;           //!< J
  double cost_std = 0.0;       //!< the noise's standard error in J (0: noise-free)
  double merit = 0.0;          //!< what the evaluator ranks (Evaluator::merit)
  bool too_sensitive = false;  //!< its estimated Ms exceeds the limit
  bool over_overshoot_limit = false;  //!< its overshoot exceeds TunerSettings::overshoot_limit
  //! It broke a safety constraint (tuning/safety.hpp), or diverged: never the best.
  bool unsafe = false;
  bool aborted = false;        //!< stopped where it crossed a bound (SimulatedEnvironment)
  //! Not run: the safety filter refused it (tuning/safety_filter.hpp), what its strategy is told.
  bool refused = false;
  std::string unsafe_reason;   //!< what it broke ("" when safe)
  //! ln K and the cost's residuals: the residual model's data point.
  LeastSquaresRefiner::Sample sample{};
};

//! The next candidate as a strategy proposes it, before the guard.
struct Proposal {
  PidGains gains;
  //! Where the per-cycle change limit is measured from: the best, or (a model proposal on its
  //! way to its target) the last experiment.
  PidGains from;
  Move move = Move::policy;
  double step = 0.0;  //!< CycleRecord::step: the policy's fraction or the probes' ln factor
  Refiner refiner = Refiner::none;
  std::string identified_model;  //!< for Move::model
  //! The proposing strategy's own prediction of J (a model proposal's, on its model); NaN: none.
  double predicted_cost = std::numeric_limits<double>::quiet_NaN();
};

std::string_view to_string(Move move);
std::string_view to_string(Refiner refiner);

}  // namespace uslc
