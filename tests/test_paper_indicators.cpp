// The paper's indicators, eq. (2): analytic crossing times (interpolated), hand-computed samples,
// not-reached levels, t0 handling, negative steps, input checks.

#include <gtest/gtest.h>

#include <cmath>
#include <cstdlib>
#include <limits>
#include <new>
#include <numbers>
#include <random>
#include <stdexcept>
#include <string>
#include <vector>

#include "support/alloc_counter.hpp"
#include "support/analytic.hpp"
#include "uslc/metrics/paper_indicators.hpp"


namespace {

using uslc::test::time_grid;
using uslc::test::second_order;
using uslc::test::first_crossing;

using uslc::paper_indicators;
using uslc::PaperIndicators;

constexpr double kNan = std::numeric_limits<double>::quiet_NaN();
constexpr double kInf = std::numeric_limits<double>::infinity();

TEST(PaperIndicators, FirstOrderNeverReachesTargetAndInterpolates95) {
  const double dt = 1e-4;
  const auto t = time_grid(dt, 20.0);
  std::vector<double> y(t.size());
  for (std::size_t k = 0; k < t.size(); ++k) y[k] = 1.0 - std::exp(-t[k]);
  const PaperIndicators p = paper_indicators(t, y, 0.0, 1.0);
  EXPECT_FALSE(p.rise_time.has_value());  // 1 - exp(-t) < 1 for every t
  ASSERT_TRUE(p.settling_time.has_value());
  // Linear interpolation error ~ dt^2/8 * |y''/y'| = 1.25e-9.
  EXPECT_NEAR(*p.settling_time, std::log(20.0), 1e-8);
  EXPECT_EQ(p.overshoot, 0.0);
  EXPECT_NEAR(p.error, std::exp(-20.0), 1e-15);
}

TEST(PaperIndicators, SecondOrderAnalytic) {
  const double dt = 1e-4;
  const auto t = time_grid(dt, 80.0);
  for (const double zeta : {0.2, 0.5, 0.7}) {
    SCOPED_TRACE("zeta = " + std::to_string(zeta));
    std::vector<double> y(t.size());
    for (std::size_t k = 0; k < t.size(); ++k) y[k] = second_order(zeta, 1.0, t[k]);
    const PaperIndicators p = paper_indicators(t, y, 0.0, 1.0);
    const double wd = std::sqrt(1.0 - zeta * zeta);
    ASSERT_TRUE(p.rise_time && p.settling_time);
    // y = 1 first at wd t = pi - acos(zeta).
    EXPECT_NEAR(*p.rise_time, (std::numbers::pi - std::acos(zeta)) / wd, 1e-7);
    const auto f = [zeta](double x) { return second_order(zeta, 1.0, x); };
    EXPECT_NEAR(*p.settling_time, first_crossing(f, 0.95, 0.0, *p.rise_time + 1e-3), 1e-7);
    // y_end = y(80) = 1 to 1e-7 for zeta >= 0.2, so phi_sigma ~ exp(-zeta pi / wd).
    const double y_end = y.back();
    EXPECT_NEAR(p.overshoot, (1.0 + std::exp(-zeta * std::numbers::pi / wd) - y_end) / y_end, 1e-7);
    EXPECT_NEAR(p.error, 1.0 - y_end, 1e-15);
    EXPECT_LE(*p.settling_time, *p.rise_time);  // 95 % is reached first
  }
}

TEST(PaperIndicators, HandComputedSamples) {
  const std::vector<double> t{0, 1, 2, 3};
  const std::vector<double> y{0, 0.5, 1.5, 1.0};
  const PaperIndicators p = paper_indicators(t, y, 0.0, 1.0);
  EXPECT_DOUBLE_EQ(p.overshoot, 0.5);  // (1.5 - 1)/1
  EXPECT_DOUBLE_EQ(p.error, 0.0);
  EXPECT_DOUBLE_EQ(*p.rise_time, 1.5);       // 0.5 -> 1.5 over [1, 2] reaches 1 halfway
  EXPECT_DOUBLE_EQ(*p.settling_time, 1.45);  // reaches 0.95 at 45 %

  // Target above the final value: error and overshoot from y_end, not from y*.
  const PaperIndicators q = paper_indicators(t, std::vector<double>{0, 0.4, 0.8, 0.8}, 0.0, 1.0);
  EXPECT_DOUBLE_EQ(q.overshoot, 0.0);
  EXPECT_NEAR(q.error, 0.2, 1e-15);
  EXPECT_FALSE(q.rise_time);
  EXPECT_FALSE(q.settling_time);
}

TEST(PaperIndicators, LevelAlreadyReachedAtT0IsTimeZero) {
  const std::vector<double> t{0, 1, 2, 3};
  const PaperIndicators p = paper_indicators(t, std::vector<double>{1.2, 1.1, 1.0, 1.0}, 0.0, 1.0);
  EXPECT_EQ(*p.rise_time, 0.0);
  EXPECT_EQ(*p.settling_time, 0.0);
  EXPECT_NEAR(p.overshoot, 0.2, 1e-15);
}

TEST(PaperIndicators, NeverReachedIsNullopt) {
  const auto t = time_grid(1e-3, 5.0);
  std::vector<double> y(t.size(), 0.0);
  for (std::size_t k = 0; k < t.size(); ++k) y[k] = 0.9 * (1.0 - std::exp(-3.0 * t[k]));
  const PaperIndicators p = paper_indicators(t, y, 0.0, 1.0);
  EXPECT_FALSE(p.rise_time.has_value());
  EXPECT_FALSE(p.settling_time.has_value());
  // Oscillation that reaches 95 % but never y*.
  for (std::size_t k = 0; k < t.size(); ++k)
    y[k] = 0.93 * (1.0 - std::cos(t[k]) * std::exp(-t[k]));  // peak 0.97
  const PaperIndicators q = paper_indicators(t, y, 0.0, 1.0);
  EXPECT_FALSE(q.rise_time.has_value());
  EXPECT_TRUE(q.settling_time.has_value());
}

TEST(PaperIndicators, ShiftByT0GivesSameIndicators) {
  const double dt = 1e-3;
  const auto t = time_grid(dt, 30.0);
  std::vector<double> y(t.size());
  for (std::size_t k = 0; k < t.size(); ++k) y[k] = second_order(0.3, 2.0, t[k]);
  const PaperIndicators ref = paper_indicators(t, y, 0.0, 1.0);
  const double t0 = 1.75;
  std::vector<double> ts, ys;
  for (std::size_t k = 0; k < 1750; ++k) {
    ts.push_back(static_cast<double>(k) * dt);
    ys.push_back(3.0);  // before t0: ignored even though it exceeds every level
  }
  for (std::size_t k = 0; k < t.size(); ++k) {
    ts.push_back(t0 + t[k]);
    ys.push_back(y[k]);
  }
  const PaperIndicators s = paper_indicators(ts, ys, t0, 1.0);
  EXPECT_NEAR(*s.rise_time, *ref.rise_time, 1e-9);
  EXPECT_NEAR(*s.settling_time, *ref.settling_time, 1e-9);
  EXPECT_DOUBLE_EQ(s.overshoot, ref.overshoot);
  EXPECT_DOUBLE_EQ(s.error, ref.error);
}

TEST(PaperIndicators, T0BetweenSamplesStartsWithInterpolatedValue) {
  const std::vector<double> t{0, 1, 2, 3};
  const std::vector<double> y{0, 1, 2, 2};
  const PaperIndicators p = paper_indicators(t, y, 0.5, 2.0);
  EXPECT_DOUBLE_EQ(*p.rise_time, 1.5);      // y = 2 at t = 2
  EXPECT_DOUBLE_EQ(*p.settling_time, 1.4);  // y = 1.9 at t = 1.9
  // y(t0) = 0.5 by interpolation: a target of 0.4 is reached at t0 itself.
  EXPECT_EQ(*paper_indicators(t, y, 0.5, 0.4).rise_time, 0.0);
  // t0 before the first sample: the first sample is the first known time.
  EXPECT_DOUBLE_EQ(*paper_indicators(t, y, -1.0, 2.0).rise_time, 3.0);
}

TEST(PaperIndicators, NegativeStepMirrorsPositive) {
  const auto t = time_grid(1e-3, 30.0);
  std::vector<double> y(t.size()), neg(t.size());
  for (std::size_t k = 0; k < t.size(); ++k) {
    y[k] = 3.0 * second_order(0.25, 1.5, t[k]);
    neg[k] = -y[k];
  }
  const PaperIndicators p = paper_indicators(t, y, 0.0, 3.0);
  const PaperIndicators n = paper_indicators(t, neg, 0.0, -3.0);
  EXPECT_GT(n.overshoot, 0.0);
  EXPECT_DOUBLE_EQ(n.overshoot, p.overshoot);
  EXPECT_DOUBLE_EQ(n.error, -p.error);
  EXPECT_DOUBLE_EQ(*n.rise_time, *p.rise_time);
  EXPECT_DOUBLE_EQ(*n.settling_time, *p.settling_time);
}

TEST(PaperIndicators, DivergedOrZeroFinalValueIsNonFinite) {
  const std::vector<double> t{0, 1, 2, 3};
  const PaperIndicators inf_end =
      paper_indicators(t, std::vector<double>{0, 1, 10, kInf}, 0.0, 1.0);
  EXPECT_FALSE(std::isfinite(inf_end.overshoot));
  EXPECT_EQ(inf_end.error, -kInf);
  EXPECT_TRUE(inf_end.rise_time.has_value());
  const PaperIndicators nan_end =
      paper_indicators(t, std::vector<double>{0, 0.2, kNan, kNan}, 0.0, 1.0);
  EXPECT_TRUE(std::isnan(nan_end.overshoot));
  EXPECT_TRUE(std::isnan(nan_end.error));
  EXPECT_FALSE(nan_end.rise_time.has_value());
  const PaperIndicators zero_end =
      paper_indicators(t, std::vector<double>{0, 0.5, 0.2, 0.0}, 0.0, 1.0);
  EXPECT_FALSE(std::isfinite(zero_end.overshoot));
  EXPECT_DOUBLE_EQ(zero_end.error, 1.0);
}

template <class F>
void expect_invalid(F f, const std::string& fragment) {
  try {
    f();
    ADD_FAILURE() << "no exception, expected one mentioning '" << fragment << "'";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find(fragment), std::string::npos) << e.what();
  }
}

TEST(PaperIndicators, RejectsBadInput) {
  const std::vector<double> t{0, 1, 2};
  const std::vector<double> y{0, 1, 1};
  expect_invalid(
      [&] {
        paper_indicators(std::vector<double>{1, 0, 2}, y, 0.0, 1.0);
      },
      "strictly increasing");
  expect_invalid(
      [&] {
        paper_indicators(t, std::vector<double>{0, 1, 1, 1}, 0.0, 1.0);
      },
      "t has 3 samples");
  expect_invalid(
      [&] {
        paper_indicators(std::vector<double>{0, kInf, 2}, y, 0.0, 1.0);
      },
      "not finite");
  expect_invalid([&] { paper_indicators(t, y, 0.0, 0.0); }, "y_target");
  expect_invalid([&] { paper_indicators(t, y, 0.0, kNan); }, "y_target");
  expect_invalid([&] { paper_indicators(t, y, 3.0, 1.0); }, "after the last sample");
}

TEST(PaperIndicators, AllocationFree) {
  const auto t = time_grid(1e-3, 10.0);
  std::vector<double> y(t.size());
  for (std::size_t k = 0; k < t.size(); ++k) y[k] = second_order(0.5, 3.0, t[k]);
  const uslc::test::AllocationCounter allocations;
  const PaperIndicators a = paper_indicators(t, y, 0.0, 1.0);
  const PaperIndicators b = uslc::paper_indicators_unchecked(t, y, 0.0, 1.0);
  EXPECT_EQ(allocations.count(), 0u);
  EXPECT_EQ(a.rise_time, b.rise_time);
}

TEST(PaperIndicators, RandomizedProperties) {
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> zeta_d(0.05, 0.95), wn_d(0.5, 50.0), amp_d(-10.0, 10.0);
  int reached = 0;  // trials that reached y*: the time checks below ran
  for (int trial = 0; trial < 300; ++trial) {
    const double zeta = zeta_d(rng), wn = wn_d(rng);
    double amp = amp_d(rng);
    if (std::abs(amp) < 0.1) amp = -1.0;
    const double gain = 0.9 + 0.2 * static_cast<double>(trial % 3) / 2.0;  // 0.9, 1.0, 1.1
    const double dt = 0.05 / wn;
    const auto t = time_grid(dt, (trial % 5 == 0 ? 0.5 : 15.0) / (zeta * wn));
    std::vector<double> y(t.size());
    for (std::size_t k = 0; k < t.size(); ++k) y[k] = gain * amp * second_order(zeta, wn, t[k]);
    const PaperIndicators p = paper_indicators(t, y, 0.0, amp);
    SCOPED_TRACE("trial " + std::to_string(trial));
    EXPECT_GE(p.overshoot, 0.0);  // y_end has the sign of y*
    EXPECT_DOUBLE_EQ(p.error, amp - y.back());
    if (p.rise_time) {
      ASSERT_TRUE(p.settling_time.has_value());  // reaching y* passes 0.95 y* first
      EXPECT_LE(*p.settling_time, *p.rise_time);
      EXPECT_GE(*p.settling_time, 0.0);
      EXPECT_LE(*p.rise_time, t.back());
      ++reached;
    }
  }
  EXPECT_GE(reached, 100);
}

}  // namespace
