#pragma once
//! The Gauss–Newton trust region on the cost's residuals (tuning/least_squares_refiner.hpp) as
//! a proposal strategy: over ln K from the best, fitted to every experiment of the episode.

#include "uslc/tuning/proposal_strategy.hpp"

namespace uslc {

struct ResidualTrustRegionSettings {
  double radius = 0.5;       //!< the first trust radius, ln K
  double min_radius = 0.01;  //!< converged below
};

//! A box in ln K: lo[i] == hi[i] fixes coordinate i.
struct LogBox {
  std::array<double, 3> lo{}, hi{};
};

class ResidualTrustRegion final : public ProposalStrategy {
 public:
  //! From the best trial, no coordinate moving more than max_step (ln of the change limit).
  ResidualTrustRegion(const ResidualTrustRegionSettings& settings, const LogBox& box,
                      double max_step, const Trial& best)
      : refiner_(box.lo, box.hi, settings.radius, settings.min_radius, max_step),
        best_(best.sample) {}

  std::optional<Proposal> propose(const History& history) override;
  void observe(const Trial& trial, bool improved) override {
    refiner_.tell(trial.sample, improved);
    if (improved) best_ = trial.sample;
  }

 private:
  LeastSquaresRefiner refiner_;
  LeastSquaresRefiner::Sample best_;
};

//! The best gains with each positive gain at exp(x[i]) (a gain that is not positive stays).
PidGains gains_at(const PidGains& best, const std::array<double, 3>& x);

}  // namespace uslc
