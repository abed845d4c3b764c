#include "uslc/plant/plant.hpp"

#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>

#include "uslc/support/shown_input.hpp"

namespace uslc {

namespace {

//! G(s) = 0 for every s: no feedthrough and every Markov parameter C A^k B zero. Such a plant
//! ignores its input, so no experiment can tell one controller from another.
bool is_zero_system(const StateSpace& ss) {
  if (ss.d.size() > 0 && ss.d.cwiseAbs().maxCoeff() != 0.0) return false;
  Eigen::MatrixXd power_b = ss.b;
  for (Eigen::Index k = 0; k < ss.a.rows(); ++k) {
    if ((ss.c * power_b).cwiseAbs().maxCoeff() != 0.0) return false;
    power_b = ss.a * power_b;
  }
  return true;
}

void refuse_zero(const StateSpace& ss, const std::string& text) {
  if (is_zero_system(ss))
    throw std::invalid_argument("Plant: the transfer function " + text +
                                " is zero: its output never depends on its input");
}

}  // namespace

Plant::Plant(const TransferFunction& tf) : tf_(tf), ss_(to_state_space(tf)) {
  refuse_zero(ss_, std::string(1, '\'').append(shown_input(tf.to_string())).append(1, '\''));
}

Plant::Plant(StateSpace ss) : ss_(std::move(ss)) {
  ss_.validate();
  if (ss_.inputs() != 1 || ss_.outputs() != 1) {
    throw std::invalid_argument("Plant: state space must be SISO, got " +
                                std::to_string(ss_.inputs()) + " inputs and " +
                                std::to_string(ss_.outputs()) + " outputs");
  }
  refuse_zero(ss_, "of the state space");
}

Plant::Plant(std::shared_ptr<const ContinuousPlant> nonlinear) : nonlinear_(std::move(nonlinear)) {
  if (!nonlinear_) throw std::invalid_argument("Plant: nonlinear plant is null");
}

const StateSpace& Plant::lti() const {
  if (!is_lti()) throw std::logic_error("Plant::lti: the plant is nonlinear");
  return ss_;
}

std::unique_ptr<ContinuousPlant> Plant::make_nonlinear() const {
  if (is_lti()) throw std::logic_error("Plant::make_nonlinear: the plant is LTI");
  return nonlinear_->clone();
}

double Plant::delay() const { return is_lti() ? ss_.delay : 0.0; }

std::optional<double> Plant::dc_gain() const {
  if (!is_lti()) return std::nullopt;
  if (tf_) return tf_->dc_gain();
  const Eigen::Index n = ss_.a.rows();
  if (n == 0) return ss_.d(0, 0);
  const Eigen::FullPivLU<Eigen::MatrixXd> lu(ss_.a);
  if (lu.isInvertible()) return (ss_.d - ss_.c * lu.solve(ss_.b))(0, 0);
  // Singular A (a pole at the origin): report the sign of G(s) as s -> 0+, probed at a small s.
  const double s = 1e-8 * (1.0 + ss_.a.norm());
  const Eigen::MatrixXd shifted = s * Eigen::MatrixXd::Identity(n, n) - ss_.a;
  const double g = (ss_.c * shifted.fullPivLu().solve(ss_.b) + ss_.d)(0, 0);
  const double inf = std::numeric_limits<double>::infinity();
  return g < 0.0 ? -inf : inf;
}

std::string Plant::describe() const {
  if (!is_lti()) return nonlinear_->describe();
  if (tf_) return tf_->to_string();
  return "state space with " + std::to_string(ss_.states()) + " states, delay " +
         std::to_string(ss_.delay) + " s";
}

}  // namespace uslc
