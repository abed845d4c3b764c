#pragma once
// A plant ticking at a fixed rate for the runtime's closed-loop tests: y is read before the
// tick's u is applied (as the offline sampled experiment records it). LTI plants advance by
// their exact ZOH discretization, nonlinear ones by classic RK4 at the tick (1 ms on plants of
// a few rad/s: local error ~1e-12, far below the indicators' resolution).

#include <Eigen/Core>
#include <memory>
#include <string>
#include <vector>

#include "uslc/plant/plant.hpp"
#include "uslc/plant/state_space.hpp"
#include "uslc/tuning/case_file.hpp"

namespace uslc::test {

class TickingPlant {
 public:
  TickingPlant(const Plant& plant, double dt) : dt_(dt) { set_plant(plant); }

  //! Replaces the plant, keeping the output continuous where the state sizes allow (a plant
  //! switch in operation: same state, new dynamics).
  void set_plant(const Plant& plant) {
    if (plant.is_lti()) {
      nonlinear_.reset();
      d_ = discretize_zoh(plant.lti(), dt_);
      if (x_.size() != d_.phi.rows()) x_ = Eigen::VectorXd::Zero(d_.phi.rows());
      next_ = x_;
    } else {
      nonlinear_ = plant.make_nonlinear();
      if (xn_.empty()) xn_ = nonlinear_->initial_state();
      k_.assign(4 * xn_.size(), 0.0);
      tmp_.assign(xn_.size(), 0.0);
    }
  }

  double output() const {
    if (nonlinear_) return nonlinear_->output(xn_.data(), t_);
    return (d_.c * x_)(0);
  }

  //! Holds u over one tick. u_limit: actuator saturation the controller does not know of.
  void advance(double u) {
    u = std::clamp(u, -actuator_limit, actuator_limit);
    if (!nonlinear_) {
      next_.noalias() = d_.phi * x_;
      next_ += d_.gamma0.col(0) * u;
      x_.swap(next_);
    } else {
      const std::size_t n = xn_.size();
      double* k1 = k_.data();
      double* k2 = k1 + n;
      double* k3 = k2 + n;
      double* k4 = k3 + n;
      nonlinear_->derivative(xn_.data(), u, t_, k1);
      for (std::size_t i = 0; i < n; ++i) tmp_[i] = xn_[i] + 0.5 * dt_ * k1[i];
      nonlinear_->derivative(tmp_.data(), u, t_ + 0.5 * dt_, k2);
      for (std::size_t i = 0; i < n; ++i) tmp_[i] = xn_[i] + 0.5 * dt_ * k2[i];
      nonlinear_->derivative(tmp_.data(), u, t_ + 0.5 * dt_, k3);
      for (std::size_t i = 0; i < n; ++i) tmp_[i] = xn_[i] + dt_ * k3[i];
      nonlinear_->derivative(tmp_.data(), u, t_ + dt_, k4);
      for (std::size_t i = 0; i < n; ++i)
        xn_[i] += dt_ / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
    }
    t_ += dt_;
  }

  double actuator_limit = std::numeric_limits<double>::infinity();

 private:
  double dt_;
  double t_ = 0.0;
  DiscreteStateSpace d_;
  Eigen::VectorXd x_, next_;
  std::unique_ptr<ContinuousPlant> nonlinear_;
  std::vector<double> xn_, k_, tmp_;
};

inline TuningCase load_repo_case(const std::string& name) {
  return load_case(std::string(USLC_SOURCE_DIR) + "/cases/" + name);
}

}  // namespace uslc::test
