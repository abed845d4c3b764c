#include "uslc/tuning/residual_trust_region.hpp"

#include <cmath>

namespace uslc {

PidGains gains_at(const PidGains& best, const std::array<double, 3>& x) {
  PidGains gains = best;
  double* gain[3] = {&gains.kp, &gains.ki, &gains.kd};
  for (std::size_t i = 0; i < 3; ++i)
    if (*gain[i] > 0.0) *gain[i] = std::exp(x[i]);
  return gains;
}

std::optional<Proposal> ResidualTrustRegion::propose(const History& history) {
  std::array<double, 3> x{};
  if (!refiner_.ask(best_, history.samples, x)) return std::nullopt;
  const PidGains& best = history.incumbent.best().gains;
  return Proposal{gains_at(best, x), best, Move::refine, 0.0, Refiner::least_squares, {}};
}

}  // namespace uslc
