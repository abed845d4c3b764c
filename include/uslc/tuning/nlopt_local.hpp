#pragma once
//! NLopt's Nelder–Mead or BOBYQA over ln K on the merit, one experiment per proposal
//! (tuning/ask_tell.hpp). Its first point is the best itself, whose merit is known: it is told
//! without an experiment.

#include "uslc/tuning/ask_tell.hpp"
#include "uslc/tuning/residual_trust_region.hpp"

namespace uslc {

struct NloptLocalSettings {
  double first_step = 0.5;  //!< the first simplex step or trust radius, ln K
  double xtol = 0.01;       //!< converged when the simplex is within this, ln K
  //! Runs again from the best once converged, each with twice the step of the one before.
  int restarts = 3;
};

class NloptLocal final : public ProposalStrategy {
 public:
  NloptLocal(AskTellOptimiser::Algorithm algorithm, const LogBox& box, double step, double xtol,
             const Trial& best);

  std::optional<Proposal> propose(const History& history) override;
  void observe(const Trial& trial, bool) override { optimiser_.tell(trial.merit); }

 private:
  AskTellOptimiser optimiser_;
  Refiner name_;
};

}  // namespace uslc
