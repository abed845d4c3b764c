#pragma once
//! Single-gain probes with pattern moves, for when the policy's direction fails at small steps:
//! one gain at a time up and down by exp(scale), by the probe rule the runtime shares
//! (search/probe_rule.hpp: the order, the skipped reverse, halving after five failures). An
//! improving probe also makes the next a little bolder (the scale times growth, at most its first
//! value); below min_scale the probes have stalled.

#include "uslc/search/probe_rule.hpp"
#include "uslc/tuning/proposal_strategy.hpp"

namespace uslc {

struct CoordinateProbeSettings {
  double scale = 0.5;       //!< ln of the first probing factor
  double min_scale = 0.01;  //!< stalled below
  double growth = 1.5;      //!< scale multiplier after an improving probe
};

class CoordinateProbes final : public ProposalStrategy {
 public:
  explicit CoordinateProbes(const CoordinateProbeSettings& settings)
      : s_(settings), rule_(settings.scale) {}

  std::optional<Proposal> propose(const History& history) override;
  void observe(const Trial& trial, bool improved) override { judge(trial, improved); }
  bool stalled() const override { return rule_.scale() < s_.min_scale; }

  //! True when the probes have improved `interval` times since they took over: the policy gets
  //! one try from the new best (PolicyLineSearch::start_trial).
  bool judge(const Trial& trial, bool improved);
  //! Taking over from the policy: the probe that last improved comes first (a pattern move);
  //! after a failed trial the policy waits twice as many improvements (at most 8) for its next.
  void take_over(bool after_failed_trial);
  //! The policy's step improved: it gets its next trial after one improving probe.
  void policy_improved() { interval_ = 1; }

 private:
  CoordinateProbeSettings s_;
  ProbeRule<double> rule_;
  int interval_ = 1, wins_ = 0;
};

}  // namespace uslc
