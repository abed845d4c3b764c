#pragma once
//! The policy's line search (Algorithm 1's executor): from the best gains a fraction `step` of
//! the way to the policy's predicted K*, the step growing after an improvement and shrinking
//! after a rejection. Once it is small the search has failed, and the plan hands over.

#include <array>
#include <functional>
#include <span>

#include "uslc/policy/features.hpp"
#include "uslc/policy/model_file.hpp"
#include "uslc/tuning/proposal_strategy.hpp"

namespace uslc {

//! Maps the features of a response to the three outputs of the policy.
using Predictor = std::function<void(std::span<const double, kFeatureCount> features,
                                     std::span<double, 3> output)>;

struct PolicyLineSearchSettings {
  double alpha = 0.1;           //!< the label's alpha (paper_delta labels)
  double initial_step = 1.0;    //!< fraction of the predicted move to K* taken at first
  double step_growth = 1.5;     //!< step multiplier after an accepted candidate (at most 1)
  double step_shrink = 0.5;     //!< step multiplier after a rejected candidate
  double min_step = 1.0 / 256;  //!< below this (without explore) the tuner has stalled
  //! Hand over once the step falls below explore_below (to probes or a refinement, as the
  //! plan says); false: the policy alone until min_step.
  bool explore = true;
  double explore_below = 1.0 / 8;
};

//! The policy as the line search asks it: its predictor, label space and feature scales.
struct PolicySetup {
  Predictor predictor;
  LabelSpace labels = LabelSpace::log_gain;
  FeatureContext context;
  //! The policy's output from the features of a trial (CycleRecord::predicted).
  std::array<double, 3> predict(const Trial& best) const;
};

class PolicyLineSearch final : public ProposalStrategy {
 public:
  PolicyLineSearch(const PolicyLineSearchSettings& settings, const PolicySetup& policy)
      : s_(settings), policy_(policy), step_(settings.initial_step) {}

  std::optional<Proposal> propose(const History& history) override;
  void observe(const Trial& trial, bool improved) override { judge(trial, improved); }
  bool stalled() const override { return step_ < s_.min_step; }

  //! What an outcome means for the plan.
  enum class Outcome {
    going_on,     //!< rejected, the step shrunk
    improved,     //!< accepted, the step grew
    small_step,   //!< rejected, and the step is now below explore_below: hand over
    failed_trial  //!< rejected on a trial the probes granted (start_trial): back to them
  };
  Outcome judge(const Trial& trial, bool improved);
  //! One try from the initial step (the probes improved the best).
  void start_trial() { on_trial_ = true, step_ = s_.initial_step; }

 private:
  PolicyLineSearchSettings s_;
  const PolicySetup& policy_;
  double step_;
  bool on_trial_ = false;
};

}  // namespace uslc
