#pragma once
//! The host side of the runtime: a loaded uslc::Policy as the runtime's plain arrays, settings
//! from the offline tuner's (tuning/runtime_learning.hpp, so both learn under one definition), and a SelfTuningPid that owns
//! its buffers and throws on bad settings. Not for embedded builds (it needs the JSON loader).

#include <string>
#include <vector>

#include "uslc/control/pid.hpp"
#include "uslc/policy/policy.hpp"
#include "uslc/runtime/self_tuning_pid.hpp"

namespace uslc::runtime {

//! A policy's network, normalisation and limits converted to Scalar arrays, and a view of them.
//! Not copyable or movable: the view points into the object.
template <class Scalar>
class HostPolicy {
 public:
  //! Throws std::invalid_argument if the policy's features are not uslc::feature_names() (the
  //! runtime computes exactly those), or a value is not finite in Scalar.
  explicit HostPolicy(const Policy& policy);
  HostPolicy(const HostPolicy&) = delete;
  HostPolicy& operator=(const HostPolicy&) = delete;
  const PolicyView<Scalar>& view() const noexcept { return view_; }

 private:
  std::vector<int> sizes_;
  std::vector<Scalar> parameters_, input_mean_, input_std_, output_mean_, output_std_, max_abs_;
  PolicyView<Scalar> view_;
};

//! The runtime's PID settings from uslc::PidSettings.
template <class Scalar>
PidConfig<Scalar> pid_config(const PidSettings& pid);
//! uslc::LabelSpace -> runtime::LabelSpace.
LabelSpace label_space(uslc::LabelSpace labels) noexcept;

//! SelfTuningPid with owned storage. Throws std::invalid_argument "SelfTuningPid: <problem>"
//! when setup fails. Not copyable or movable (the runtime points into its storage).
template <class Scalar>
class HostSelfTuningPid : public SelfTuningPid<Scalar> {
 public:
  HostSelfTuningPid(const Settings<Scalar>& settings, const Policy& policy);
  HostSelfTuningPid(const HostSelfTuningPid&) = delete;
  HostSelfTuningPid& operator=(const HostSelfTuningPid&) = delete;

 private:
  HostPolicy<Scalar> policy_;
  std::vector<Scalar> t_, y_, u_, work_;
};

extern template class HostPolicy<float>;
extern template class HostPolicy<double>;
extern template class HostSelfTuningPid<float>;
extern template class HostSelfTuningPid<double>;

}  // namespace uslc::runtime
