#pragma once
//! One interface for every way the tuner chooses its next gains (the plan, tuning/plan.hpp,
//! decides which follows which): propose from what is known, then observe the outcome.

#include <optional>
#include <span>
#include <vector>

#include "uslc/experiment/step_experiment.hpp"
#include "uslc/tuning/incumbent.hpp"
#include "uslc/tuning/trial.hpp"

namespace uslc {

//! What a strategy may read when it proposes: the episode so far (a relearning starts another).
struct History {
  const Incumbent& incumbent;
  //! Every trial's residual-model sample, this episode's, the latest last.
  const std::vector<LeastSquaresRefiner::Sample>& samples;
  std::span<const StepResponse> responses;  //!< this episode's, the latest last
  const Trial& latest;
  bool latest_accepted = false;  //!< CycleRecord::accepted of the latest
};

class ProposalStrategy {
 public:
  virtual ~ProposalStrategy() = default;
  //! The next gains; nothing hands over to what follows in the plan.
  virtual std::optional<Proposal> propose(const History& history) = 0;
  //! The outcome of its last proposal: the trial as run (after the guard) and whether it
  //! became the descent's best.
  virtual void observe(const Trial& trial, bool improved) = 0;
  //! True when it can do no more (the tuner stops, "stalled"), checked before the budget.
  virtual bool stalled() const { return false; }
};

}  // namespace uslc
