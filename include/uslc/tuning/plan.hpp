#pragma once
//! Which strategy follows which, built from the settings. One episode of learning:
//!
//!   ModelProposals ─► descent 1 ─► Restart ─► descent 2 ─► … ─► descent n ─► NloptLocal restarts
//!
//! A descent: PolicyLineSearch; once its step is small, a refinement (ResidualTrustRegion, or
//! NloptLocal where the best is too sensitive or the settings say so) until it converges; or,
//! with Refinement::probes, CoordinateProbes that give the policy a try after improving. After
//! the last descent the best of all is refined again (NloptLocal, twice the step each time);
//! when the last restart converges the plan has nothing more to propose.

#include <memory>

#include "uslc/tuning/coordinate_probes.hpp"
#include "uslc/tuning/model_proposals.hpp"
#include "uslc/tuning/policy_line_search.hpp"
#include "uslc/tuning/restart.hpp"

namespace uslc {

struct TunerSettings;
class Descent;

class TuningPlan final : public ProposalStrategy {
 public:
  //! incumbent: the episode's, which the plan returns to the best of all after the descents.
  //! later_descents: the controller has D (the initial Kd > 0) for the later descents.
  TuningPlan(const TunerSettings& settings, const PidSettings& controller,
             const ExperimentSettings& experiment, const PolicySetup& policy, Incumbent& incumbent,
             bool later_descents);
  ~TuningPlan() override;

  std::optional<Proposal> propose(const History& history) override;
  void observe(const Trial& trial, bool improved) override;
  bool stalled() const override;

 private:
  enum class Stage { model, descent, restart, restarts };
  std::unique_ptr<Descent> new_descent() const;
  bool another_descent() const;

  const TunerSettings& s_;
  const PolicySetup& policy_;
  Incumbent& incumbent_;
  ModelProposals model_;
  Stage stage_;
  std::unique_ptr<Descent> descent_;
  std::unique_ptr<Restart> start_;
  std::unique_ptr<ProposalStrategy> refinement_;  // the restarts'
  int descents_ = 1, restart_ = 0;
  bool descents_on_;            // later descents enabled (settings, Kd > 0)
  bool descents_over_ = false;  // a later start diverged, or the last later descent converged
  bool later_ = false;          // a later descent is running: the best is its own
};

//! The refinement of a descent (restart 0) or of the restarts after them, from the best: in a
//! box of two decades around it inside the limits' bounds.
std::unique_ptr<ProposalStrategy> make_refinement(const TunerSettings& settings, const Trial& best,
                                                  int restart);

}  // namespace uslc
