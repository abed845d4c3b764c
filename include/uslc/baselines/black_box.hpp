#pragma once
//! Model-free baselines over experiments: Nelder-Mead and BOBYQA (NLopt) and random search, in
//! log-gain space, with the cost J of each experiment as the objective. They run through the same
//! Environment, budget (TunerSettings::max_cycles experiments), stop rules and best-so-far rule as
//! the uslc tuner, and return the same TuningResult (docs/BASELINES.md).

#include <cstdint>

#include "uslc/tuning/tuner.hpp"

namespace uslc {

enum class BlackBoxMethod {
  nelder_mead,  //!< NLopt LN_NELDERMEAD
  bobyqa,       //!< NLopt LN_BOBYQA (quadratic trust-region model)
  random        //!< uniform samples in the log-gain box (seeded)
};

struct BlackBoxOptions {
  //! Search box: each of ln Kp, ln Ki, ln Kd within ln(10) * box_decades of the initial value,
  //! intersected with the absolute bounds of TunerSettings::limits (search/log_box.hpp; 2 is
  //! its kLogBoxFactor, the box of every other search of uslc).
  double box_decades = 2.0;
  double initial_step = 1.0;        //!< first step in ln gain (simplex size, trust radius)
  double divergence_penalty = 1e3;  //!< added to J for the optimiser when an experiment diverges
  std::uint64_t seed = 1;           //!< random search only
  //! Nelder-Mead and BOBYQA: when the optimiser converges before the budget, start it again from
  //! the best point so far with the initial step, at most this many times; -1: until the budget
  //! is spent (restarted local search, as a user with a budget would run it).
  int restarts = 0;
  //! Throws std::invalid_argument naming the bad value.
  void validate() const;
};

//! Runs the method from the initial gains (all three > 0: the search is over ln K). Experiment 0
//! is the initial gains; the best is never worse than it. Stops at the threshold, when the target
//! is met, after max_cycles experiments, or when the optimiser has converged after its restarts
//! ("stalled"). History
//! records carry move = the method's name, predicted = 0 and step = 0. Throws
//! std::invalid_argument for invalid settings or a gain <= 0; an Environment failure propagates.
TuningResult tune_black_box(Environment& environment, BlackBoxMethod method, const PidGains& initial,
                            const TunerSettings& settings, const BlackBoxOptions& options = {},
                            const CycleCallback& on_cycle = {});

}  // namespace uslc
