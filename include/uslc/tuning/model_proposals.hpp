#pragma once
//! Model proposals: after an experiment, fit a low-order model to the episode's responses
//! (analysis/identification.hpp), minimise J on it under a limit on the model's Ms
//! (tuning/model_proposal.hpp) and run those gains; again, with every response so far, after
//! each proposal the evaluator accepts. A proposal that would not move the gains, or the third
//! rejected target in a row, or a rejected one that diverged or was too sensitive, or one the safety filter refused, hands over.

#include <optional>

#include "uslc/analysis/identification.hpp"
#include "uslc/tuning/proposal_strategy.hpp"

namespace uslc {

struct TunerSettings;

struct ModelProposalSettings {
  int proposals = 8;  //!< at most this many in a row; 0 turns them off
  //! A proposal keeps the model's Ms within this times max_sensitivity (2 when that is off):
  //! the model is only a fit, and a loop whose estimated Ms is above the limit is rejected.
  double ms_margin = 0.97;
};

class ModelProposals final : public ProposalStrategy {
 public:
  //! The experiments of this controller and settings, under the tuner's settings (all kept by
  //! reference: they outlive the tuning).
  ModelProposals(const TunerSettings& settings, const PidSettings& controller,
                 const ExperimentSettings& experiment)
      : s_(settings), controller_(controller), experiment_(experiment) {}

  std::optional<Proposal> propose(const History& history) override;
  void observe(const Trial& trial, bool improved) override;

 private:
  const TunerSettings& s_;
  const PidSettings& controller_;
  const ExperimentSettings& experiment_;
  bool active_ = true;
  bool last_ = false;     // the last proposal was one (the trial observed next is its own)
  bool clipped_ = false;  // and the change limit held it short of its target
  int made_ = 0, rejections_ = 0;
  std::optional<PidGains> target_;      // the last proposal's gains before the guard
  std::optional<IdentifiedModel> fit_;  // and its model
};

//! True when some gain of b differs from a's by more than the fraction tolerance (in ln).
bool gains_differ(const PidGains& a, const PidGains& b, double tolerance);

}  // namespace uslc
