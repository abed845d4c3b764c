#include "uslc/tuning/restart.hpp"

namespace uslc {

std::optional<Proposal> Restart::propose(const History& history) {
  if (proposed_) return std::nullopt;
  proposed_ = true;
  const PidGains& best = history.incumbent.best().gains;
  PidGains gains = best;
  gains.kd *= s_.kd_factor;
  gains.kp *= s_.pi_factor;
  gains.ki *= s_.pi_factor;
  return Proposal{gains, best, Move::restart, 0.0, Refiner::none, {}};
}

}  // namespace uslc
