//! Tests of metrics/response_shape: analytic values (monotone, damped oscillation, linear u),
//! the window start, error paths and an allocation-free unchecked path.

#include <gtest/gtest.h>

#include <cmath>
#include <numbers>
#include <stdexcept>
#include <vector>

#include "support/alloc_counter.hpp"
#include "uslc/metrics/response_shape.hpp"

namespace {

using uslc::response_shape;

std::vector<double> linspace(double a, double b, int n) {
  std::vector<double> v(static_cast<std::size_t>(n));
  for (int i = 0; i < n; ++i) v[static_cast<std::size_t>(i)] = a + (b - a) * i / (n - 1);
  return v;
}

TEST(ResponseShape, MonotoneResponseMovesByItsRise) {
  const auto t = linspace(0.0, 5.0, 2001);
  std::vector<double> y;
  for (double ti : t) y.push_back(1.0 - std::exp(-ti));
  const auto s = response_shape(t, y, {}, 0.0, 1.0);
  EXPECT_NEAR(s.y_variation, y.back() - y.front(), 1e-12);
  EXPECT_EQ(s.error_sign_changes, 0);  // never reaches 1
  EXPECT_EQ(s.u_final, 0.0);           // no u recorded
  EXPECT_EQ(s.u_variation, 0.0);
}

TEST(ResponseShape, DampedOscillationCrossesAtKnownTimes) {
  // y = 1 - e^(-zeta w t)/sqrt(1-zeta^2) sin(wd t + phi) crosses 1 where wd t + phi = k pi.
  const double zeta = 0.5, w = 100.0, wd = w * std::sqrt(1.0 - zeta * zeta), phi = std::acos(zeta);
  const double window = 0.2;
  const auto t = linspace(0.0, window, 2001);
  std::vector<double> y;
  for (double ti : t)
    y.push_back(1.0 - std::exp(-zeta * w * ti) / std::sqrt(1.0 - zeta * zeta) * std::sin(wd * ti + phi));
  int expected = 0;
  for (int k = 1; (k * std::numbers::pi - phi) / wd < window; ++k) ++expected;
  ASSERT_EQ(expected, 5);
  const auto s = response_shape(t, y, {}, 0.0, 1.0);
  EXPECT_EQ(s.error_sign_changes, expected);
  // The output moves up by 1 plus twice each extremum's distance from 1, as a lower bound
  // (sampling can only cut the peaks).
  double extremes = 0.0;
  for (int k = 1; k * std::numbers::pi / wd < window; ++k)
    extremes += std::exp(-zeta * w * k * std::numbers::pi / wd);
  EXPECT_LE(s.y_variation, 1.0 + 2.0 * extremes + 1e-12);
  EXPECT_GT(s.y_variation, 1.0 + 2.0 * extremes - 1e-3);
}

TEST(ResponseShape, InputTailMeanAndVariation) {
  const auto t = linspace(0.0, 1.0, 1001);
  std::vector<double> y(t.size(), 0.0), u;
  for (double ti : t) u.push_back(ti);  // the tail t >= 0.9 holds samples 0.900 ... 1.000
  const auto s = response_shape(t, y, u, 0.0, 1.0);
  EXPECT_NEAR(s.u_final, 0.95, 1e-12);
  EXPECT_NEAR(s.u_variation, 1.0, 1e-12);
}

TEST(ResponseShape, OnlyTheWindowAfterT0Counts) {
  const auto t = linspace(-1.0, 1.0, 2001);
  std::vector<double> y, u;
  for (double ti : t) y.push_back(ti < 0.0 ? std::sin(40.0 * ti) : 0.5), u.push_back(ti < 0.0 ? 9.0 : 2.0);
  const auto s = response_shape(t, y, u, 0.0, 1.0);
  EXPECT_EQ(s.y_variation, 0.0);
  EXPECT_EQ(s.u_variation, 0.0);
  EXPECT_EQ(s.u_final, 2.0);
  EXPECT_EQ(s.error_sign_changes, 0);
}

TEST(ResponseShape, BadInputIsRefused) {
  const auto t = linspace(0.0, 1.0, 11);
  const std::vector<double> y(11, 0.0), short_u(10, 0.0);
  EXPECT_THROW(response_shape(t, y, short_u, 0.0, 1.0), std::invalid_argument);
  std::vector<double> backwards = t;
  std::swap(backwards[3], backwards[4]);
  EXPECT_THROW(response_shape(backwards, y, {}, 0.0, 1.0), std::invalid_argument);
  EXPECT_THROW(response_shape(t, y, {}, 2.0, 1.0), std::invalid_argument);  // t0 after the end
}

TEST(ResponseShape, UncheckedPathDoesNotAllocate) {
  const auto t = linspace(0.0, 1.0, 1001);
  std::vector<double> y, u;
  for (double ti : t) y.push_back(std::sin(30.0 * ti)), u.push_back(std::cos(30.0 * ti));
  const uslc::test::AllocationCounter allocations;
  const auto s = uslc::response_shape_unchecked(t, y, u, 0.0, 0.5);
  EXPECT_EQ(allocations.count(), 0);
  EXPECT_GT(s.error_sign_changes, 0);
}

}  // namespace
