#include "uslc/runtime/host.hpp"

#include <cmath>
#include <stdexcept>
#include <string>

namespace uslc::runtime {

static_assert(kFeatures == kFeatureCount, "runtime features must be the policy's features");
static_assert(kOutputs == kPolicyOutputCount, "runtime outputs must be the policy's outputs");

namespace {

template <class Scalar>
std::vector<Scalar> convert(const Eigen::VectorXd& v, const char* what) {
  std::vector<Scalar> out(static_cast<std::size_t>(v.size()));
  for (Eigen::Index i = 0; i < v.size(); ++i) {
    out[static_cast<std::size_t>(i)] = static_cast<Scalar>(v[i]);
    if (!std::isfinite(out[static_cast<std::size_t>(i)]))
      throw std::invalid_argument(std::string("HostPolicy: ") + what + "[" + std::to_string(i) +
                                  "] is not finite in the runtime's precision");
  }
  return out;
}

}  // namespace

template <class Scalar>
HostPolicy<Scalar>::HostPolicy(const Policy& policy) {
  const auto& names = policy.feature_names();
  const auto& expected = uslc::feature_names();
  if (names.size() != expected.size())
    throw std::invalid_argument("HostPolicy: the policy has " + std::to_string(names.size()) +
                                " features, the runtime computes " + std::to_string(expected.size()));
  for (std::size_t i = 0; i < names.size(); ++i)
    if (names[i] != expected[i])
      throw std::invalid_argument("HostPolicy: feature " + std::to_string(i) + " is '" + names[i] +
                                  "', the runtime computes '" + std::string(expected[i]) + "'");
  const PolicyModel& m = policy.model();
  sizes_ = m.network.layer_sizes();
  if (static_cast<int>(sizes_.size()) - 1 > kMaxLayers)
    throw std::invalid_argument("HostPolicy: more than " + std::to_string(kMaxLayers) + " layers");
  parameters_ = convert<Scalar>(m.network.parameters(), "parameters");
  input_mean_ = convert<Scalar>(m.normalisation.input_mean, "input_mean");
  input_std_ = convert<Scalar>(m.normalisation.input_std, "input_std");
  output_mean_ = convert<Scalar>(m.normalisation.output_mean, "output_mean");
  output_std_ = convert<Scalar>(m.normalisation.output_std, "output_std");
  max_abs_ = convert<Scalar>(m.limits.max_abs, "max_abs");
  view_.layer_count = static_cast<int>(sizes_.size()) - 1;
  view_.sizes = sizes_.data();
  view_.parameters = parameters_.data();
  view_.input_mean = input_mean_.data();
  view_.input_std = input_std_.data();
  view_.output_mean = output_mean_.data();
  view_.output_std = output_std_.data();
  view_.max_abs = max_abs_.data();
  view_.max_norm = static_cast<Scalar>(m.limits.max_norm);
  view_.labels = label_space(m.label_space);
  if (!view_.valid()) throw std::invalid_argument("HostPolicy: the converted policy is not valid");
}

template <class Scalar>
PidConfig<Scalar> pid_config(const PidSettings& pid) {
  PidConfig<Scalar> c;
  c.gains = {static_cast<Scalar>(pid.gains.kp), static_cast<Scalar>(pid.gains.ki),
             static_cast<Scalar>(pid.gains.kd), static_cast<Scalar>(pid.gains.n)};
  c.u_min = static_cast<Scalar>(pid.u_min);
  c.u_max = static_cast<Scalar>(pid.u_max);
  c.setpoint_weight_p = static_cast<Scalar>(pid.setpoint_weight_p);
  c.setpoint_weight_d = static_cast<Scalar>(pid.setpoint_weight_d);
  c.anti_windup = pid.anti_windup == uslc::AntiWindup::none       ? AntiWindup::none
                  : pid.anti_windup == uslc::AntiWindup::clamping ? AntiWindup::clamping
                                                                  : AntiWindup::back_calculation;
  c.tracking_gain = static_cast<Scalar>(pid.tracking_gain);
  return c;
}

LabelSpace label_space(uslc::LabelSpace labels) noexcept {
  return labels == uslc::LabelSpace::log_gain ? LabelSpace::log_gain : LabelSpace::paper_delta;
}

template <class Scalar>
HostSelfTuningPid<Scalar>::HostSelfTuningPid(const Settings<Scalar>& settings, const Policy& policy)
    : policy_(policy) {
  const int capacity = SelfTuningPid<Scalar>::required_capacity(settings);
  t_.assign(static_cast<std::size_t>(capacity > 0 ? capacity : 1), Scalar(0));
  y_.assign(t_.size(), Scalar(0));
  u_.assign(t_.size(), Scalar(0));
  work_.assign(static_cast<std::size_t>(2 * policy_.view().widest()), Scalar(0));
  const Workspace<Scalar> w{t_.data(), y_.data(), u_.data(), capacity, work_.data(),
                            static_cast<int>(work_.size())};
  const SetupError e = this->setup(settings, policy_.view(), w);
  if (e != SetupError::ok) throw std::invalid_argument(std::string("SelfTuningPid: ") + to_string(e));
}

template class HostPolicy<float>;
template class HostPolicy<double>;
template class HostSelfTuningPid<float>;
template class HostSelfTuningPid<double>;
template PidConfig<float> pid_config<float>(const PidSettings&);
template PidConfig<double> pid_config<double>(const PidSettings&);

}  // namespace uslc::runtime
