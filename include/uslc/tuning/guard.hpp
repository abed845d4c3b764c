#pragma once
//! The one gate every proposal passes, whichever strategy made it: the per-cycle change limit
//! and the bounds (safety/gain_limits.hpp), then Theorem 1's region (safety/theorem1.hpp).
//! The safety filter (tuning/safety_filter.hpp) judges what the guard lets through.

#include <optional>

#include "uslc/safety/gain_limits.hpp"
#include "uslc/safety/theorem1.hpp"
#include "uslc/tuning/trial.hpp"

namespace uslc {

class Guard {
 public:
  Guard(const GainLimits& limits, const std::optional<LipschitzBounds>& omega_theta,
        double input_gain)
      : limits_(limits), omega_theta_(omega_theta), input_gain_(input_gain) {}

  //! The gains to run for a proposal.
  PidGains apply(const Proposal& proposal) const {
    PidGains gains = limit_gains(proposal.from, proposal.gains, limits_);
    if (omega_theta_)
      gains = project_into_omega_theta(proposal.from, gains, *omega_theta_, input_gain_);
    return gains;
  }

 private:
  GainLimits limits_;
  std::optional<LipschitzBounds> omega_theta_;
  double input_gain_;
};

}  // namespace uslc
