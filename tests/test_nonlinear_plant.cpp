// Nonlinear class-(1) plants: integration under ZOH input, built-ins, muParser expressions.

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include "uslc/plant/nonlinear_plant.hpp"
#include "uslc/plant/plant.hpp"
#include "uslc/plant/state_space.hpp"

namespace {

using uslc::ContinuousPlant;
using uslc::integrate_held_input;
using uslc::OdeTolerance;
using uslc::SecondOrderPlant;

// Integrates sample by sample with u[k] held over [k ts, (k+1) ts]; returns x1 at every sample.
std::vector<double> simulate(ContinuousPlant& plant, const std::vector<double>& u, double ts,
                             const OdeTolerance& tolerance = {}) {
  std::vector<double> x = plant.initial_state();
  std::vector<double> y{plant.output(x.data(), 0.0)};
  for (std::size_t k = 0; k < u.size(); ++k) {
    const double t0 = static_cast<double>(k) * ts;
    const double t1 = static_cast<double>(k + 1) * ts;
    EXPECT_TRUE(integrate_held_input(plant, x, u[k], t0, t1, tolerance)) << k;
    y.push_back(plant.output(x.data(), t1));
  }
  return y;
}

double max_abs(const std::vector<double>& v) {
  double m = 0.0;
  for (double e : v) m = std::max(m, std::fabs(e));
  return m;
}

double max_abs_difference(const std::vector<double>& a, const std::vector<double>& b) {
  double m = 0.0;
  for (std::size_t i = 0; i < a.size(); ++i) m = std::max(m, std::fabs(a[i] - b[i]));
  return m;
}

TEST(NonlinearPlant, SecondOrderDerivative) {
  auto pendulum = uslc::make_pendulum({4.0, 0.5, 2.0});
  double dxdt[2];
  const double x[2] = {0.3, -0.2};
  pendulum->derivative(x, 0.7, 0.0, dxdt);
  EXPECT_DOUBLE_EQ(dxdt[0], -0.2);
  EXPECT_DOUBLE_EQ(dxdt[1], -4.0 * std::sin(0.3) + 0.5 * 0.2 + 2.0 * 0.7);
  EXPECT_EQ(pendulum->states(), 2);
  EXPECT_EQ(pendulum->w(), 2.0);
  EXPECT_EQ(pendulum->output(x, 0.0), 0.3);
  EXPECT_EQ(pendulum->initial_state(), (std::vector<double>{0.0, 0.0}));
  EXPECT_NE(pendulum->describe().find("pendulum"), std::string::npos);

  auto duffing = uslc::make_duffing({0.3, 1.0, 0.5, 1.5});
  duffing->derivative(x, 0.7, 0.0, dxdt);
  EXPECT_NEAR(dxdt[1], 0.3 * 0.2 - 0.3 - 0.5 * 0.027 + 1.5 * 0.7, 1e-14);
  auto vdp = uslc::make_van_der_pol({2.0, 1.0});
  vdp->derivative(x, 0.7, 0.0, dxdt);
  EXPECT_NEAR(dxdt[1], 2.0 * (1 - 0.09) * -0.2 - 0.3 + 0.7, 1e-14);
}

TEST(NonlinearPlant, ConstructorValidates) {
  auto f = [](double, double, double) { return 0.0; };
  const double nan = std::numeric_limits<double>::quiet_NaN();
  EXPECT_THROW(SecondOrderPlant(nullptr, 1.0), std::invalid_argument);
  EXPECT_THROW(SecondOrderPlant(f, 0.0), std::invalid_argument);
  EXPECT_THROW(SecondOrderPlant(f, -1.0), std::invalid_argument);
  EXPECT_THROW(SecondOrderPlant(f, nan), std::invalid_argument);
  EXPECT_THROW(SecondOrderPlant(f, 1.0, nan), std::invalid_argument);
  EXPECT_THROW(SecondOrderPlant(f, 1.0, 0.0, std::numeric_limits<double>::infinity()),
               std::invalid_argument);
  EXPECT_THROW(uslc::make_pendulum({nan, 0.5, 1.0}), std::invalid_argument);
  EXPECT_THROW(uslc::make_duffing({0.3, 1.0, 0.5, 0.0}), std::invalid_argument);
  EXPECT_THROW(uslc::make_van_der_pol({nan, 1.0}), std::invalid_argument);
}

// Small angles: sin(x1) ~ x1, so the pendulum follows its linearisation
// x'' = -omega0^2 x - damping x' + w u, here integrated exactly by ZOH discretization.
// Returns max |y - y_lin| / max |y_lin| for an input giving |x1| ~ amplitude.
double pendulum_linearisation_gap(double amplitude, const OdeTolerance& tolerance) {
  const uslc::PendulumParameters p{4.0, 0.5, 2.0};
  const double ts = 0.01;
  const int count = 1000;
  // Static gain w/omega0^2; the input switches sign every 2 s.
  std::vector<double> u(count);
  for (int k = 0; k < count; ++k) {
    u[k] = ((k / 200) % 2 ? -1.0 : 1.0) * amplitude * p.omega0_squared / p.w;
  }
  uslc::StateSpace lin;
  lin.a = (Eigen::MatrixXd(2, 2) << 0, 1, -p.omega0_squared, -p.damping).finished();
  lin.b = (Eigen::MatrixXd(2, 1) << 0, p.w).finished();
  lin.c = (Eigen::MatrixXd(1, 2) << 1, 0).finished();
  lin.d = Eigen::MatrixXd::Zero(1, 1);
  const uslc::DiscreteStateSpace d = uslc::discretize_zoh(lin, ts);
  std::vector<double> y_lin;
  Eigen::Vector2d x = Eigen::Vector2d::Zero();
  y_lin.push_back(x(0));
  for (int k = 0; k < count; ++k) {
    x = d.phi * x + d.gamma0 * u[k];
    y_lin.push_back(x(0));
  }
  EXPECT_GT(max_abs(y_lin), 0.5 * amplitude);
  auto pendulum = uslc::make_pendulum(p);
  const std::vector<double> y = simulate(*pendulum, u, ts, tolerance);
  return max_abs_difference(y, y_lin) / max_abs(y_lin);
}

TEST(NonlinearPlant, PendulumSmallAnglesMatchLinearisation) {
  EXPECT_LT(pendulum_linearisation_gap(1e-3, {}), 1e-4);  // default tolerances
  // What is left is the nonlinearity itself (sin x - x ~ x^3/6, plus the resulting phase
  // drift), so the gap scales with amplitude^2: measured 3.5e-6 at 1e-3, 3.5e-8 at 1e-4.
  const double gap3 = pendulum_linearisation_gap(1e-3, {1e-15, 1e-12});
  const double gap4 = pendulum_linearisation_gap(1e-4, {1e-16, 1e-12});
  EXPECT_LT(gap3, 1e-5);
  EXPECT_LT(gap4, 1e-7);
  EXPECT_NEAR(gap3 / gap4, 100.0, 1.0);
}

TEST(NonlinearPlant, DuffingSettlesAtStaticEquilibrium) {
  // Constant u: the equilibrium solves alpha x + beta x^3 = w u (here x + 0.5 x^3 = 1).
  auto duffing = uslc::make_duffing({0.3, 1.0, 0.5, 1.0});
  std::vector<double> x = duffing->initial_state();
  ASSERT_TRUE(integrate_held_input(*duffing, x, 1.0, 0.0, 150.0));
  double root = 1.0;
  for (int i = 0; i < 50; ++i)
    root -= (root + 0.5 * root * root * root - 1.0) / (1.0 + 1.5 * root * root);
  EXPECT_NEAR(x[0], root, 1e-6);
  EXPECT_NEAR(x[1], 0.0, 1e-6);
}

TEST(NonlinearPlant, VanDerPolAndDuffingStayFinite) {
  auto vdp = uslc::make_van_der_pol({1.0, 1.0});
  const std::vector<double> y = simulate(*vdp, std::vector<double>(2000, 0.5), 0.01);
  for (double v : y) ASSERT_TRUE(std::isfinite(v));
  // The limit cycle of mu = 1 has an amplitude near 2 (shifted by the constant input).
  EXPECT_GT(max_abs(std::vector<double>(y.begin() + 1000, y.end())), 1.5);
  EXPECT_LT(max_abs(y), 3.5);

  auto stiff = uslc::make_van_der_pol({20.0, 1.0});
  std::vector<double> x{2.0, 0.0};
  EXPECT_TRUE(integrate_held_input(*stiff, x, 0.0, 0.0, 50.0));
  EXPECT_TRUE(std::isfinite(x[0]) && std::isfinite(x[1]));

  auto duffing = uslc::make_duffing({});
  const std::vector<double> yd = simulate(*duffing, std::vector<double>(1000, 3.0), 0.02);
  for (double v : yd) ASSERT_TRUE(std::isfinite(v));
}

TEST(NonlinearPlant, DivergenceReturnsFalse) {
  // x'' = x^2 from x = 1 blows up in finite time.
  SecondOrderPlant blowup([](double x1, double, double) { return x1 * x1; }, 1.0, 1.0, 0.0);
  std::vector<double> x = blowup.initial_state();
  EXPECT_FALSE(integrate_held_input(blowup, x, 0.0, 0.0, 100.0));

  SecondOrderPlant nan_after(
      [](double x1, double, double) {
        return x1 > 0.5 ? std::numeric_limits<double>::quiet_NaN() : 0.0;
      },
      1.0);
  x = nan_after.initial_state();
  EXPECT_FALSE(integrate_held_input(nan_after, x, 1.0, 0.0, 5.0));

  SecondOrderPlant calm([](double, double, double) { return 0.0; }, 1.0);
  x = {0.0, 0.0};
  EXPECT_FALSE(integrate_held_input(calm, x, std::numeric_limits<double>::quiet_NaN(), 0.0, 1.0));
  x = {0.0, 0.0};
  EXPECT_TRUE(integrate_held_input(calm, x, 1.0, 2.0, 2.0));  // empty interval: nothing happens
  EXPECT_EQ(x, (std::vector<double>{0.0, 0.0}));
  EXPECT_TRUE(integrate_held_input(calm, x, 1.0, 0.0, 2.0));  // x1 = t^2/2 exactly
  EXPECT_NEAR(x[0], 2.0, 1e-9);
  EXPECT_NEAR(x[1], 2.0, 1e-9);
  EXPECT_THROW(integrate_held_input(calm, x, 1.0, 1.0, 0.0), std::invalid_argument);
  std::vector<double> wrong{0.0};
  EXPECT_THROW(integrate_held_input(calm, wrong, 1.0, 0.0, 1.0), std::invalid_argument);
}

TEST(NonlinearExpression, EqualsBuiltInPendulum) {
  const uslc::PendulumParameters p{4.0, 0.5, 2.0};
  auto builtin = uslc::make_pendulum(p);
  auto expression = uslc::make_expression_plant("-4*sin(x1) - 0.5*x2", 2.0);
  std::vector<double> u(500);
  for (int k = 0; k < 500; ++k) u[k] = std::sin(0.02 * k) * 3.0;
  const std::vector<double> a = simulate(*builtin, u, 0.01);
  const std::vector<double> b = simulate(*expression, u, 0.01);
  EXPECT_LT(max_abs_difference(a, b), 1e-9);
  EXPECT_GT(max_abs(a), 0.1);  // large angles: the nonlinearity matters here
}

TEST(NonlinearExpression, EqualsBuiltInWithTimeAndInitialState) {
  SecondOrderPlant lambda(
      [](double x1, double x2, double t) { return -x1 * x1 * x1 - 0.2 * x2 + std::cos(t); }, 1.5,
      0.3, -0.1);
  auto expression = uslc::make_expression_plant("-x1^3 - 0.2*x2 + cos(t)", 1.5, 0.3, -0.1);
  EXPECT_EQ(expression->initial_state(), (std::vector<double>{0.3, -0.1}));
  EXPECT_NE(expression->describe().find("-x1^3 - 0.2*x2 + cos(t)"), std::string::npos);
  const std::vector<double> u(800, 0.25);
  EXPECT_LT(max_abs_difference(simulate(lambda, u, 0.01), simulate(*expression, u, 0.01)), 1e-9);
}

TEST(NonlinearExpression, RejectsBadExpressions) {
  for (const char* text : {"sin(x1", "x3 + 1", "x1 +* 2", "", "foo(x1)"}) {
    SCOPED_TRACE(text);
    try {
      uslc::make_expression_plant(text, 1.0);
      FAIL() << "no error";
    } catch (const std::invalid_argument& e) {
      EXPECT_NE(std::string(e.what()).find("position"), std::string::npos) << e.what();
    }
  }
  EXPECT_THROW(uslc::make_expression_plant("x1", 0.0), std::invalid_argument);
}

//! The message of the std::invalid_argument make_expression_plant(text) must throw.
std::string expression_error(const std::string& text) {
  try {
    uslc::make_expression_plant(text, 1.0);
  } catch (const std::invalid_argument& e) {
    return e.what();
  }
  ADD_FAILURE() << "accepted: " << text.substr(0, 80);
  return "";
}

TEST(NonlinearExpression, RefusesSideEffectsAndSeveralValues) {
  // muParser's '=' would assign to the bound state variables in the middle of an ODE step.
  for (const char* text : {"x1=5", "x2 = x1", "-x1 + (t=3)", "x1 += 1", "x1*=2"})
    EXPECT_NE(expression_error(text).find("assignment"), std::string::npos) << text;
  EXPECT_NE(expression_error("x1, x2").find("one value expected"), std::string::npos);
  // Comparisons are values, not assignments.
  for (const char* text : {"x1 == 0 ? 1 : -x1", "x1 <= 0 ? 0 : -x1", "(x1 >= 1) + (x2 != 0)"}) {
    SCOPED_TRACE(text);
    auto plant = uslc::make_expression_plant(text, 1.0);
    double dx[2];
    const double x[2] = {0.0, 0.0};
    plant->derivative(x, 0.0, 0.0, dx);
    EXPECT_TRUE(std::isfinite(dx[1]));
  }
}

TEST(NonlinearExpression, RefusesLongAndDeepExpressions) {
  const std::string long_text = "x1" + std::string(20000, ' ');
  EXPECT_NE(expression_error(long_text).find("more than 10000"), std::string::npos);
  // The echo of the expression is cut to 80 characters.
  EXPECT_LT(expression_error(long_text).size(), 300u);
  const std::string deep = std::string(4990, '(') + "x1" + std::string(4990, ')');
  auto plant = uslc::make_expression_plant(deep, 1.0);  // muParser does not recurse: fine
  double dx[2];
  const double x[2] = {0.5, 0.0};
  plant->derivative(x, 0.0, 0.0, dx);
  EXPECT_DOUBLE_EQ(dx[1], 0.5);
}

TEST(NonlinearExpression, CloneIsIndependent) {
  auto original = uslc::make_expression_plant("-2*x1 + 3*x2 + t", 1.0);
  std::unique_ptr<ContinuousPlant> copy = original->clone();
  double d1[2], d2[2];
  const double xa[2] = {1.0, 0.0};
  const double xb[2] = {5.0, 2.0};
  // Interleaved calls: a copy that shared the original's variables would read stale values.
  original->derivative(xa, 0.0, 0.5, d1);
  copy->derivative(xb, 0.0, 1.5, d2);
  EXPECT_DOUBLE_EQ(d1[1], -2.0 + 0.5);
  EXPECT_DOUBLE_EQ(d2[1], -10.0 + 6.0 + 1.5);
  original.reset();  // the copy must not refer to the destroyed original
  copy->derivative(xa, 1.0, 0.0, d2);
  EXPECT_DOUBLE_EQ(d2[1], -2.0 + 1.0);
  std::unique_ptr<ContinuousPlant> second = copy->clone();
  copy.reset();
  second->derivative(xb, 0.0, 0.0, d2);
  EXPECT_DOUBLE_EQ(d2[1], -10.0 + 6.0);
}

TEST(NonlinearExpression, ClonesRunConcurrently) {
  auto prototype = uslc::make_expression_plant("-4*sin(x1) - 0.5*x2", 2.0);
  const std::vector<double> u(300, 1.0);
  const std::vector<double> expected = simulate(*prototype->clone(), u, 0.01);
  std::vector<std::vector<double>> results(4);
  std::vector<std::thread> threads;
  for (auto& result : results) {
    threads.emplace_back([&prototype, &u, &result] {
      auto plant = prototype->clone();
      std::vector<double> x = plant->initial_state();
      for (std::size_t k = 0; k < u.size(); ++k) {
        integrate_held_input(*plant, x, u[k], 0.01 * k, 0.01 * (k + 1));
      }
      result = x;
    });
  }
  for (auto& t : threads) t.join();
  for (const auto& result : results) EXPECT_DOUBLE_EQ(result[0], expected.back());
}

TEST(Plant, WrapsNonlinear) {
  std::shared_ptr<const ContinuousPlant> prototype = uslc::make_van_der_pol({1.0, 2.0});
  const uslc::Plant plant(prototype);
  EXPECT_FALSE(plant.is_lti());
  EXPECT_FALSE(plant.dc_gain().has_value());
  EXPECT_EQ(plant.delay(), 0.0);
  EXPECT_EQ(plant.describe(), prototype->describe());
  EXPECT_THROW(plant.lti(), std::logic_error);
  auto a = plant.make_nonlinear();
  auto b = plant.make_nonlinear();
  EXPECT_NE(a.get(), b.get());
  EXPECT_EQ(a->describe(), prototype->describe());
  EXPECT_THROW(uslc::Plant(std::shared_ptr<const ContinuousPlant>()), std::invalid_argument);
}

}  // namespace
