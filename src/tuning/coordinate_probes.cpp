#include "uslc/tuning/coordinate_probes.hpp"

#include <algorithm>
#include <cmath>

namespace uslc {

std::optional<Proposal> CoordinateProbes::propose(const History& history) {
  const PidGains& best = history.incumbent.best().gains;
  PidGains gains = best;
  double* gain[3] = {&gains.kp, &gains.ki, &gains.kd};
  *gain[rule_.gain()] *= std::exp(rule_.log_factor());
  return Proposal{gains, best, Move::explore, rule_.scale(), Refiner::none, {}};
}

bool CoordinateProbes::judge(const Trial&, bool improved) {
  if (improved) {
    // The same probe comes first again, a little bolder (a pattern move).
    rule_.improved();
    rule_.grow(s_.growth, s_.scale);
    if (++wins_ < interval_) return false;
    wins_ = 0;
    return true;
  }
  rule_.failed();
  return false;
}

void CoordinateProbes::take_over(bool after_failed_trial) {
  if (after_failed_trial) interval_ = std::min(2 * interval_, 8);
  rule_.resume();
}

}  // namespace uslc
