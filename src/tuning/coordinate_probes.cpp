#include "uslc/tuning/coordinate_probes.hpp"

#include <algorithm>
#include <cmath>

namespace uslc {

std::optional<Proposal> CoordinateProbes::propose(const History& history) {
  const PidGains& best = history.incumbent.best().gains;
  PidGains gains = best;
  double* gain[3] = {&gains.kp, &gains.ki, &gains.kd};
  *gain[probe_ / 2] *= std::exp(probe_ % 2 ? -scale_ : scale_);
  return Proposal{gains, best, Move::explore, scale_, Refiner::none, {}};
}

bool CoordinateProbes::judge(const Trial&, bool improved) {
  if (improved) {
    // The same probe comes first again, a little bolder (a pattern move).
    good_probe_ = probe_;
    failures_ = 0;
    scale_ = std::min(scale_ * s_.growth, s_.scale);
    if (++wins_ < interval_) return false;
    wins_ = 0;
    return true;
  }
  // Next probe; right after a win its reverse only goes back to a worse point: skip it.
  probe_ = (probe_ + 1) % 6;
  if (failures_ == 0 && probe_ == (good_probe_ ^ 1)) probe_ = (probe_ + 1) % 6;
  if (++failures_ >= kFailuresToHalve) failures_ = 0, scale_ *= 0.5;
  return false;
}

void CoordinateProbes::take_over(bool after_failed_trial) {
  if (after_failed_trial) interval_ = std::min(2 * interval_, 8);
  probe_ = good_probe_;
}

}  // namespace uslc
