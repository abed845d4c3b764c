#pragma once
//! A later descent's start: J has many local minima at the edge where the response stops
//! reaching y*, and they differ most in Kd (docs/TUNING.md); once a descent's refinement has
//! converged, the next starts from that descent's best with more D, and a little more P and I
//! to keep its speed (more D alone damps the loop off the cliff of J).

#include "uslc/tuning/proposal_strategy.hpp"

namespace uslc {

struct DescentSettings {
  //! Descents in all, the first included; 1 turns the later ones off. Why 6: measured on the
  //! benchmark batch (docs/TUNING.md).
  int count = 6;
  //! Kd times this at a later descent's start (within the change limit); 0 or 1 turns the later
  //! descents off, and a controller without D (Kd = 0) never has them.
  double kd_factor = 4.0;
  //! Kp and Ki times this at that start; > 0, 1 keeps them.
  double pi_factor = 1.5;
};

class Restart final : public ProposalStrategy {
 public:
  explicit Restart(const DescentSettings& settings) : s_(settings) {}
  //! Once: the best with the factors.
  std::optional<Proposal> propose(const History& history) override;
  void observe(const Trial&, bool) override {}

 private:
  DescentSettings s_;
  bool proposed_ = false;
};

}  // namespace uslc
