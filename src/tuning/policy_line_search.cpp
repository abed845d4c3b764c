#include "uslc/tuning/policy_line_search.hpp"

#include <algorithm>
#include <cmath>

namespace uslc {
namespace {

//! The candidate a fraction `step` of the way from the best gains to the predicted K*.
PidGains toward(const PidGains& best, const std::array<double, 3>& d, double step,
                LabelSpace labels, double alpha) {
  PidGains out = best;
  double* k[3] = {&out.kp, &out.ki, &out.kd};
  const double b[3] = {best.kp, best.ki, best.kd};
  for (int i = 0; i < 3; ++i) {
    if (labels == LabelSpace::log_gain) {
      *k[i] = b[i] > 0.0 ? b[i] * std::exp(step * d[i]) : b[i];
    } else {
      const double target = d[i] + alpha * b[i];  // K* = d + alpha K
      *k[i] = b[i] + step * (target - b[i]);
    }
  }
  return out;
}

}  // namespace

std::array<double, 3> PolicySetup::predict(const Trial& best) const {
  std::array<double, kFeatureCount> features{};
  std::array<double, 3> prediction{};
  compute_features(best.evaluation, best.diverged, best.gains, context, features);
  predictor(features, prediction);
  return prediction;
}

std::optional<Proposal> PolicyLineSearch::propose(const History& history) {
  const Trial& best = history.incumbent.best();
  const PidGains gains = toward(best.gains, policy_.predict(best), step_, policy_.labels, s_.alpha);
  return Proposal{gains, best.gains, Move::policy, step_, Refiner::none, {}};
}

PolicyLineSearch::Outcome PolicyLineSearch::judge(const Trial&, bool improved) {
  if (improved) {
    on_trial_ = false;
    step_ = std::min(1.0, step_ * s_.step_growth);
    return Outcome::improved;
  }
  step_ *= s_.step_shrink;
  if (!s_.explore) return Outcome::going_on;
  if (on_trial_) {
    on_trial_ = false;
    return Outcome::failed_trial;
  }
  return step_ < s_.explore_below ? Outcome::small_step : Outcome::going_on;
}

}  // namespace uslc
