#include "uslc/plant/state_space.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>
#include <unsupported/Eigen/MatrixFunctions>

namespace uslc {

namespace {

std::string shape(const Eigen::MatrixXd& m) {
  return std::to_string(m.rows()) + "x" + std::to_string(m.cols());
}

// Van Loan: exp([[A B],[0 0]] h) = [[e^{Ah}, int_0^h e^{As} ds B],[0 I]].
struct ExpIntegral {
  Eigen::MatrixXd phi;    // e^{Ah}
  Eigen::MatrixXd gamma;  // int_0^h e^{As} ds B
};

ExpIntegral exp_integral(const Eigen::MatrixXd& a, const Eigen::MatrixXd& b, double h) {
  const Eigen::Index n = a.rows();
  const Eigen::Index m = b.cols();
  if (n == 0) return {Eigen::MatrixXd(0, 0), Eigen::MatrixXd(0, m)};
  if (h == 0.0) return {Eigen::MatrixXd::Identity(n, n), Eigen::MatrixXd::Zero(n, m)};
  Eigen::MatrixXd augmented = Eigen::MatrixXd::Zero(n + m, n + m);
  augmented.topLeftCorner(n, n) = a * h;
  augmented.topRightCorner(n, m) = b * h;
  const Eigen::MatrixXd e = augmented.exp();
  return {e.topLeftCorner(n, n), e.topRightCorner(n, m)};
}

}  // namespace

void StateSpace::validate() const {
  const Eigen::Index n = a.rows();
  if (a.cols() != n) throw std::invalid_argument("state space: A must be square, got " + shape(a));
  if (b.rows() != n) {
    throw std::invalid_argument("state space: B has " + std::to_string(b.rows()) + " rows, A has " +
                                std::to_string(n));
  }
  if (c.cols() != n) {
    throw std::invalid_argument("state space: C has " + std::to_string(c.cols()) +
                                " columns, A has " + std::to_string(n));
  }
  if (d.rows() != c.rows() || d.cols() != b.cols()) {
    throw std::invalid_argument("state space: D is " + shape(d) + ", expected " +
                                std::to_string(c.rows()) + "x" + std::to_string(b.cols()));
  }
  if (!a.allFinite() || !b.allFinite() || !c.allFinite() || !d.allFinite()) {
    throw std::invalid_argument("state space: non-finite matrix entry");
  }
  if (!std::isfinite(delay) || delay < 0.0) {
    throw std::invalid_argument("state space: delay must be finite and >= 0, got " +
                                std::to_string(delay));
  }
}

StateSpace to_state_space(const TransferFunction& tf) {
  // Re-validate: the struct may have been filled by hand.
  const TransferFunction g = TransferFunction::from_coefficients(tf.num, tf.den, tf.delay);
  const int n = g.order();
  const double lead = g.den.front();
  // Monic denominator s^n + a1 s^{n-1} + ... + an and numerator b0 s^n + ... + bn (padded).
  std::vector<double> den(g.den.size());
  for (std::size_t i = 0; i < den.size(); ++i) den[i] = g.den[i] / lead;
  std::vector<double> num(static_cast<std::size_t>(n) + 1, 0.0);
  const std::size_t offset = num.size() - g.num.size();
  for (std::size_t i = 0; i < g.num.size(); ++i) num[offset + i] = g.num[i] / lead;

  StateSpace ss;
  ss.delay = g.delay;
  const double d = num[0];  // feedthrough; nonzero only for a biproper function
  ss.a = Eigen::MatrixXd::Zero(n, n);
  ss.b = Eigen::MatrixXd::Zero(n, 1);
  ss.c = Eigen::MatrixXd::Zero(1, n);
  ss.d = Eigen::MatrixXd::Constant(1, 1, d);
  if (n > 0) {
    // Controllable canonical form (MATLAB tf2ss): first row -a1..-an, ones on the subdiagonal,
    // B = e1, C = the strictly proper remainder num - d*den, highest power first.
    for (int j = 0; j < n; ++j) ss.a(0, j) = -den[static_cast<std::size_t>(j) + 1];
    for (int i = 1; i < n; ++i) ss.a(i, i - 1) = 1.0;
    ss.b(0, 0) = 1.0;
    for (int j = 0; j < n; ++j) {
      const std::size_t k = static_cast<std::size_t>(j) + 1;
      ss.c(0, j) = num[k] - d * den[k];
    }
  }
  return ss;
}

DiscreteStateSpace discretize_zoh(const StateSpace& sys, double ts) {
  if (!std::isfinite(ts) || ts <= 0.0) {
    throw std::invalid_argument("discretize_zoh: sample time must be finite and > 0, got " +
                                std::to_string(ts));
  }
  sys.validate();
  const Eigen::Index n = sys.a.rows();
  const Eigen::Index m = sys.b.cols();

  // L = d*ts + tau, 0 <= tau < ts. A ratio within 1e-9 of an integer counts as whole samples,
  // so that e.g. 0.3/0.1 = 2.9999999999999996 gives d = 3, tau = 0.
  const double ratio = sys.delay / ts;
  const double nearest = std::round(ratio);
  double whole = std::floor(ratio);
  double tau = 0.0;
  if (std::fabs(ratio - nearest) <= 1e-9 * std::max(1.0, ratio)) {
    whole = nearest;
  } else {
    tau = sys.delay - whole * ts;
    if (tau < 0.0) tau = 0.0;
    if (tau >= ts) {  // rounding put us one sample short
      whole += 1.0;
      tau = 0.0;
    }
  }
  if (whole > static_cast<double>(std::numeric_limits<int>::max())) {
    throw std::invalid_argument("discretize_zoh: delay is too many samples");
  }

  DiscreteStateSpace out;
  out.ts = ts;
  out.delay_samples = static_cast<int>(whole);
  const ExpIntegral full = exp_integral(sys.a, sys.b, ts);
  out.phi = full.phi;
  if (tau == 0.0) {
    out.gamma0 = full.gamma;
    out.gamma1 = Eigen::MatrixXd::Zero(n, m);
    out.c = sys.c;
    out.d = sys.d;
    return out;
  }
  // Astrom-Wittenmark: over one sample the delayed input is u[k-d-1] for the first tau seconds
  // and u[k-d] for the remaining ts-tau seconds.
  const ExpIntegral late = exp_integral(sys.a, sys.b, ts - tau);  // gives Gamma0, e^{A(ts-tau)}
  const ExpIntegral early = exp_integral(sys.a, sys.b, tau);      // int_0^tau e^{As} ds B
  out.gamma0 = late.gamma;
  out.gamma1 = late.phi * early.gamma;
  // The feedthrough keeps D: at t = k ts the delayed input is u[k-d-1] (fractional_delay > 0).
  out.c = sys.c;
  out.d = sys.d;
  out.fractional_delay = tau;
  return out;
}

double zoh_dc_gain_mismatch(const StateSpace& sys, const DiscreteStateSpace& sampled) {
  const Eigen::Index n = sys.a.rows();
  if (n == 0) return 0.0;
  const Eigen::MatrixXd gamma = sampled.gamma0 + sampled.gamma1;
  if (!sampled.phi.allFinite() || !gamma.allFinite()) return 0.0;
  const Eigen::FullPivLU<Eigen::MatrixXd> a_lu(sys.a);
  const Eigen::FullPivLU<Eigen::MatrixXd> phi_lu(Eigen::MatrixXd::Identity(n, n) - sampled.phi);
  // Near-singular A or I - Phi (an integrator, a very slow pole): the DC gain is not defined
  // well enough to compare.
  if (a_lu.rcond() < 1e-12 || phi_lu.rcond() < 1e-12) return 0.0;
  // rcond is an estimate: an integrator of a balanced realisation passed it (the batch's
  // (s+6)^2/(s (s+1)^2 (s+36)) was refused open loop and in discrete mode). The poles decide.
  const Eigen::VectorXcd poles = sys.a.eigenvalues();
  const double fastest = poles.cwiseAbs().maxCoeff();
  if (poles.cwiseAbs().minCoeff() <= 1e-9 * fastest) return 0.0;
  const Eigen::MatrixXd a_inv_b = a_lu.solve(sys.b);
  const Eigen::MatrixXd continuous = sys.d - sys.c * a_inv_b;
  const Eigen::MatrixXd discrete = sampled.d + sampled.c * phi_lu.solve(gamma);
  const double scale = sys.c.norm() * a_inv_b.norm() + sys.d.norm();
  if (!(scale > 0.0) || !std::isfinite(scale)) return 0.0;
  return (discrete - continuous).norm() / scale;
}

}  // namespace uslc
