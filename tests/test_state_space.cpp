// State-space realization and exact ZOH discretization, with integer and fractional delays.

#include <gtest/gtest.h>

#include <cmath>
#include <complex>
#include <limits>
#include <random>
#include <vector>

#include "uslc/plant/plant.hpp"
#include "uslc/plant/state_space.hpp"
#include "uslc/plant/transfer_function.hpp"

namespace {

using uslc::DiscreteStateSpace;
using uslc::discretize_zoh;
using uslc::parse_transfer_function;
using uslc::StateSpace;
using uslc::to_state_space;
using uslc::TransferFunction;

std::complex<double> evaluate(const std::vector<double>& p, std::complex<double> s) {
  std::complex<double> v = 0.0;
  for (double c : p) v = v * s + c;
  return v;
}

// C (sI - A)^{-1} B + D.
std::complex<double> evaluate(const StateSpace& ss, std::complex<double> s) {
  const Eigen::Index n = ss.a.rows();
  const Eigen::MatrixXcd shifted =
      s * Eigen::MatrixXcd::Identity(n, n) - ss.a.cast<std::complex<double>>();
  const Eigen::MatrixXcd x = shifted.fullPivLu().solve(ss.b.cast<std::complex<double>>());
  return (ss.c.cast<std::complex<double>>() * x)(0, 0) + ss.d(0, 0);
}

// Unit-step response (u[k] = 1 for k >= 0) of the discrete system at the samples 0..count-1.
std::vector<double> step_response(const DiscreteStateSpace& sys, int count) {
  std::vector<double> y;
  Eigen::VectorXd x = Eigen::VectorXd::Zero(sys.phi.rows());
  auto u = [](int k) { return k >= 0 ? 1.0 : 0.0; };
  for (int k = 0; k < count; ++k) {
    const int j = k - sys.delay_samples;
    // With a fractional delay the feedthrough sees the previous held input.
    y.push_back((sys.c * x)(0) + sys.d(0, 0) * u(sys.fractional_delay > 0.0 ? j - 1 : j));
    x = sys.phi * x + sys.gamma0.col(0) * u(j) + sys.gamma1.col(0) * u(j - 1);
  }
  return y;
}

TEST(StateSpace, ControllableCanonicalForm) {
  const StateSpace ss = to_state_space(parse_transfer_function("(2s+3)/(s^2+4s+5)"));
  Eigen::MatrixXd a(2, 2);
  a << -4, -5, 1, 0;
  EXPECT_EQ(ss.a, a);
  EXPECT_EQ(ss.b, (Eigen::MatrixXd(2, 1) << 1, 0).finished());
  EXPECT_EQ(ss.c, (Eigen::MatrixXd(1, 2) << 2, 3).finished());
  EXPECT_EQ(ss.d(0, 0), 0.0);
  EXPECT_NO_THROW(ss.validate());
}

TEST(StateSpace, BiproperFeedthrough) {
  // (3s^2 + 1)/(2s^2 + 2s + 4) = 1.5 + (-1.5s - 5)/(... monic: s^2 + s + 2), raw coefficients.
  const TransferFunction tf = TransferFunction::from_coefficients({3, 0, 1}, {2, 2, 4});
  const StateSpace ss = to_state_space(tf);
  EXPECT_DOUBLE_EQ(ss.d(0, 0), 1.5);
  EXPECT_DOUBLE_EQ(ss.c(0, 0), -1.5);
  EXPECT_DOUBLE_EQ(ss.c(0, 1), 0.5 - 3.0);
  for (std::complex<double> s : {std::complex<double>(0.3, 1.2), std::complex<double>(-2, 5)}) {
    const std::complex<double> expected = evaluate(tf.num, s) / evaluate(tf.den, s);
    EXPECT_LT(std::abs(evaluate(ss, s) - expected), 1e-12 * std::abs(expected));
  }
}

TEST(StateSpace, RealizationMatchesFrequencyResponse) {
  for (const char* text :
       {"(0.069s^2+8.41s+0.91)/(s^4+25.14s^3+161.8s^2+16.75s+1.28)", "(s+6)^2/(s*(s+1)^2*(s+36))",
        "exp(-2*s)/(1+10*s)^2", "(1-0.5s)/(s+1)^3"}) {
    SCOPED_TRACE(text);
    const TransferFunction tf = parse_transfer_function(text);
    const StateSpace ss = to_state_space(tf);
    EXPECT_EQ(ss.states(), tf.order());
    EXPECT_DOUBLE_EQ(ss.delay, tf.delay);
    for (double w : {0.01, 0.3, 1.0, 7.0, 100.0}) {
      const std::complex<double> s(0.1, w);
      const std::complex<double> expected = evaluate(tf.num, s) / evaluate(tf.den, s);
      EXPECT_LT(std::abs(evaluate(ss, s) - expected), 1e-10 * std::abs(expected)) << w;
    }
  }
}

TEST(StateSpace, StaticGain) {
  const StateSpace ss = to_state_space(parse_transfer_function("4"));
  EXPECT_EQ(ss.states(), 0);
  EXPECT_EQ(ss.inputs(), 1);
  EXPECT_EQ(ss.outputs(), 1);
  EXPECT_DOUBLE_EQ(ss.d(0, 0), 4.0);
  const DiscreteStateSpace dss = discretize_zoh(ss, 0.1);
  EXPECT_EQ(dss.phi.rows(), 0);
  EXPECT_EQ(step_response(dss, 3), (std::vector<double>{4.0, 4.0, 4.0}));
  const uslc::Plant plant(ss);
  EXPECT_DOUBLE_EQ(*plant.dc_gain(), 4.0);
}

TEST(StateSpace, ValidateRejects) {
  StateSpace ss = to_state_space(parse_transfer_function("1/(s^2+s+1)"));
  StateSpace bad = ss;
  bad.a = Eigen::MatrixXd::Zero(2, 3);
  EXPECT_THROW(bad.validate(), std::invalid_argument);
  bad = ss;
  bad.b = Eigen::MatrixXd::Zero(3, 1);
  EXPECT_THROW(bad.validate(), std::invalid_argument);
  bad = ss;
  bad.c = Eigen::MatrixXd::Zero(1, 3);
  EXPECT_THROW(bad.validate(), std::invalid_argument);
  bad = ss;
  bad.d = Eigen::MatrixXd::Zero(2, 1);
  EXPECT_THROW(bad.validate(), std::invalid_argument);
  bad = ss;
  bad.a(0, 0) = std::numeric_limits<double>::quiet_NaN();
  EXPECT_THROW(bad.validate(), std::invalid_argument);
  bad = ss;
  bad.delay = -0.1;
  EXPECT_THROW(bad.validate(), std::invalid_argument);
  EXPECT_THROW(discretize_zoh(bad, 0.1), std::invalid_argument);
  EXPECT_THROW(discretize_zoh(ss, 0.0), std::invalid_argument);
  EXPECT_THROW(discretize_zoh(ss, -1.0), std::invalid_argument);
  EXPECT_THROW(discretize_zoh(ss, std::numeric_limits<double>::infinity()), std::invalid_argument);
}

TEST(StateSpaceZoh, FirstOrderAnalytic) {
  for (double a : {0.5, 2.0, 30.0}) {
    for (double ts : {1e-3, 0.1, 1.0}) {
      const StateSpace ss = to_state_space(TransferFunction::from_coefficients({1.0}, {1.0, a}));
      const DiscreteStateSpace d = discretize_zoh(ss, ts);
      const double phi = std::exp(-a * ts);
      const double gamma = -std::expm1(-a * ts) / a;
      EXPECT_NEAR(d.phi(0, 0), phi, 1e-14 * phi);
      EXPECT_NEAR(d.gamma0(0, 0), gamma, 1e-13 * gamma);
      EXPECT_EQ(d.gamma1(0, 0), 0.0);
      EXPECT_EQ(d.delay_samples, 0);
      EXPECT_EQ(d.ts, ts);
    }
  }
}

TEST(StateSpaceZoh, DoubleIntegratorAnalytic) {
  // 1/s^2 in controllable form: A = [[0 0],[1 0]], B = e1, C = [0 1].
  // Phi = I + A ts, Gamma = [ts, ts^2/2].
  const StateSpace ss = to_state_space(parse_transfer_function("1/s^2"));
  const double ts = 0.25;
  const DiscreteStateSpace d = discretize_zoh(ss, ts);
  Eigen::MatrixXd phi(2, 2);
  phi << 1, 0, ts, 1;
  EXPECT_LT((d.phi - phi).norm(), 1e-15);
  EXPECT_NEAR(d.gamma0(0, 0), ts, 1e-15);
  EXPECT_NEAR(d.gamma0(1, 0), ts * ts / 2, 1e-15);
  // Step response y = t^2/2 at the samples.
  const std::vector<double> y = step_response(d, 20);
  for (int k = 0; k < 20; ++k) EXPECT_NEAR(y[k], std::pow(k * ts, 2) / 2, 1e-12) << k;
}

TEST(StateSpaceZoh, PropertyAGammaEqualsPhiMinusIdentityB) {
  // d/dh of the integral: A int_0^h e^{As} ds B = (e^{Ah} - I) B, for random A, B.
  std::mt19937_64 rng(11);
  std::normal_distribution<double> normal;
  for (int trial = 0; trial < 50; ++trial) {
    const int n = 1 + trial % 5;
    StateSpace ss;
    ss.a = Eigen::MatrixXd::NullaryExpr(n, n, [&] { return normal(rng); });
    ss.b = Eigen::MatrixXd::NullaryExpr(n, 2, [&] { return normal(rng); });
    ss.c = Eigen::MatrixXd::Ones(1, n);
    ss.d = Eigen::MatrixXd::Zero(1, 2);
    const double ts = 0.05 * (1 + trial % 7);
    const DiscreteStateSpace d = discretize_zoh(ss, ts);
    const Eigen::MatrixXd lhs = ss.a * d.gamma0;
    const Eigen::MatrixXd rhs = (d.phi - Eigen::MatrixXd::Identity(n, n)) * ss.b;
    EXPECT_LT((lhs - rhs).norm(), 1e-12 * (1.0 + rhs.norm())) << trial;
  }
}

// Step response of e^{-Ls}/(s+1) sampled at k*ts: 1 - e^{-(k ts - L)} once k ts >= L.
void check_delayed_first_order(double delay, double ts, int expected_whole) {
  SCOPED_TRACE(delay);
  TransferFunction tf = TransferFunction::from_coefficients({1.0}, {1.0, 1.0}, delay);
  const DiscreteStateSpace d = discretize_zoh(to_state_space(tf), ts);
  EXPECT_EQ(d.delay_samples, expected_whole);
  const int count = 100;
  const std::vector<double> y = step_response(d, count);
  for (int k = 0; k < count; ++k) {
    const double t = k * ts - delay;
    const double expected = t >= 0.0 ? -std::expm1(-t) : 0.0;
    EXPECT_NEAR(y[k], expected, 1e-12) << "k = " << k;
  }
}

TEST(StateSpaceZoh, IntegerDelayStepResponse) {
  check_delayed_first_order(0.0, 0.1, 0);
  check_delayed_first_order(0.3, 0.1, 3);  // 0.3/0.1 = 2.9999999999999996: rounded to 3
  check_delayed_first_order(2.0, 0.5, 4);
  TransferFunction tf = TransferFunction::from_coefficients({1.0}, {1.0, 1.0}, 0.3);
  const DiscreteStateSpace d = discretize_zoh(to_state_space(tf), 0.1);
  EXPECT_TRUE(d.gamma1.isZero(0.0));
  EXPECT_EQ(d.fractional_delay, 0.0);
  tf.delay = 0.3 + 1e-12;  // within 1e-9 of whole samples: rounded
  EXPECT_EQ(discretize_zoh(to_state_space(tf), 0.1).delay_samples, 3);
  EXPECT_EQ(discretize_zoh(to_state_space(tf), 0.1).fractional_delay, 0.0);
}

TEST(StateSpaceZoh, FractionalDelayStepResponse) {
  check_delayed_first_order(0.05, 0.1, 0);
  check_delayed_first_order(0.25, 0.1, 2);
  check_delayed_first_order(0.37, 0.1, 3);
  check_delayed_first_order(1.999, 0.5, 3);
  TransferFunction tf = TransferFunction::from_coefficients({1.0}, {1.0, 1.0}, 0.25);
  const DiscreteStateSpace d = discretize_zoh(to_state_space(tf), 0.1);
  EXPECT_NEAR(d.fractional_delay, 0.05, 1e-15);
  // Gamma0 + Gamma1 is the delay-free Gamma.
  EXPECT_NEAR(d.gamma0(0, 0) + d.gamma1(0, 0), -std::expm1(-0.1), 1e-15);
  EXPECT_NEAR(d.gamma1(0, 0), std::exp(-0.05) * -std::expm1(-0.05), 1e-15);
}

TEST(StateSpaceZoh, BiproperWithDelays) {
  // (s+2)/(s+1) = 1 + 1/(s+1): delayed step response 2 - e^{-(t-L)} for t >= L.
  for (double delay : {0.0, 0.2, 0.25, 0.05}) {
    SCOPED_TRACE(delay);
    TransferFunction tf = TransferFunction::from_coefficients({1.0, 2.0}, {1.0, 1.0}, delay);
    const DiscreteStateSpace d = discretize_zoh(to_state_space(tf), 0.1);
    const std::vector<double> y = step_response(d, 60);
    for (int k = 0; k < 60; ++k) {
      const double t = k * 0.1 - delay;
      const double expected = t >= -1e-12 ? 2.0 - std::exp(-std::max(t, 0.0)) : 0.0;
      EXPECT_NEAR(y[k], expected, 1e-12) << "k = " << k;
    }
  }
  // The discrete state has the continuous dimension; D is kept.
  TransferFunction tf = TransferFunction::from_coefficients({1.0, 2.0}, {1.0, 1.0}, 0.25);
  const DiscreteStateSpace d = discretize_zoh(to_state_space(tf), 0.1);
  EXPECT_EQ(d.phi.rows(), 1);
  EXPECT_EQ(d.d(0, 0), 1.0);
  EXPECT_NEAR(d.fractional_delay, 0.05, 1e-15);
}

TEST(Plant, StateSpaceDcGainAndSiso) {
  StateSpace ss;
  ss.a = (Eigen::MatrixXd(2, 2) << -1, 0.5, 0, -2).finished();
  ss.b = (Eigen::MatrixXd(2, 1) << 1, 2).finished();
  ss.c = (Eigen::MatrixXd(1, 2) << 3, -1).finished();
  ss.d = Eigen::MatrixXd::Constant(1, 1, 0.25);
  const uslc::Plant plant(ss);
  const double expected = (ss.d - ss.c * ss.a.inverse() * ss.b)(0, 0);
  ASSERT_TRUE(plant.dc_gain().has_value());
  EXPECT_NEAR(*plant.dc_gain(), expected, 1e-14);
  EXPECT_FALSE(plant.transfer_function().has_value());
  EXPECT_FALSE(plant.describe().empty());

  StateSpace integrator = to_state_space(parse_transfer_function("-2/(s*(s+1))"));
  EXPECT_EQ(*uslc::Plant(integrator).dc_gain(), -std::numeric_limits<double>::infinity());
  integrator.c *= -1.0;
  EXPECT_EQ(*uslc::Plant(integrator).dc_gain(), std::numeric_limits<double>::infinity());

  StateSpace mimo = ss;
  mimo.b = Eigen::MatrixXd::Ones(2, 2);
  mimo.d = Eigen::MatrixXd::Zero(1, 2);
  EXPECT_THROW(uslc::Plant{mimo}, std::invalid_argument);
  StateSpace invalid = ss;
  invalid.delay = std::numeric_limits<double>::quiet_NaN();
  EXPECT_THROW(uslc::Plant{invalid}, std::invalid_argument);
}

}  // namespace

// The DC-gain accuracy check does not apply to a plant with an integrator (its DC gain is
// infinite): the batch's ah-integrating plant, which passed the rcond estimate, was refused
// open loop and in discrete mode as "losing accuracy". An ordinary lag still compares to ~1e-15.
TEST(StateSpaceZoh, DcGainCheckSkipsIntegratorsAndFlagsStiffPlants) {
  for (const char* tf : {"(s+6)^2/(s*(s+1)^2*(s+36))", "1/(s*(s+1))", "1/s^2"}) {
    const StateSpace ss = to_state_space(uslc::parse_transfer_function(tf));
    for (double ts : {0.0005, 0.01, 0.3})
      EXPECT_EQ(zoh_dc_gain_mismatch(ss, discretize_zoh(ss, ts)), 0.0) << tf << " " << ts;
  }
  const StateSpace lag = to_state_space(uslc::parse_transfer_function("1/((s+1)*(0.1*s+1))"));
  EXPECT_LT(zoh_dc_gain_mismatch(lag, discretize_zoh(lag, 0.01)), 1e-12);
}
