//! Tests of policy/features: names, known values, finite and in-range outputs for NaN, inf and
//! not-reached inputs, and scale-freeness (time and amplitude scaling leave the features
//! unchanged).

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <optional>
#include <random>
#include <set>
#include <string>
#include <vector>

#include "support/alloc_counter.hpp"  // the one translation unit of test_features that includes it
#include "uslc/metrics/evaluation.hpp"
#include "uslc/policy/features.hpp"

namespace {

using uslc::FeatureContext;
using uslc::kFeatureCount;
using uslc::PidGains;
using uslc::StepEvaluation;
using Features = std::array<double, kFeatureCount>;

constexpr double inf = std::numeric_limits<double>::infinity();
constexpr double nan = std::numeric_limits<double>::quiet_NaN();
constexpr double kLog = 12.0;  // the documented clamp of every log feature

//! Documented ranges, per feature index.
struct Range {
  double lo, hi;
};
constexpr std::array<Range, kFeatureCount> kRanges = {{{-1, 5},
                                                       {-5, 5},
                                                       {-kLog, kLog},
                                                       {-kLog, kLog},
                                                       {0, 5},
                                                       {-kLog, kLog},
                                                       {0, 5},
                                                       {-kLog, kLog},
                                                       {-kLog, kLog},
                                                       {-kLog, kLog},
                                                       {-kLog, kLog},
                                                       {0, 1},
                                                       {-kLog, kLog},
                                                       {-kLog, kLog},
                                                       {-kLog, kLog},
                                                       {-kLog, kLog},
                                                       {0, 2}}};

void expect_finite_in_range(const Features& f) {
  for (int i = 0; i < kFeatureCount; ++i) {
    const double v = f[static_cast<std::size_t>(i)];
    EXPECT_TRUE(std::isfinite(v)) << "feature " << i;
    EXPECT_GE(v, kRanges[static_cast<std::size_t>(i)].lo) << "feature " << i;
    EXPECT_LE(v, kRanges[static_cast<std::size_t>(i)].hi) << "feature " << i;
  }
}

//! A sampled underdamped second-order step response (zeta, omega) of amplitude a over
//! [0, window], n samples; time_scale stretches the time axis (same y samples).
struct Response {
  std::vector<double> t, y;
};

Response second_order(double zeta, double omega, double amplitude, double window, int n,
                      double time_scale = 1.0) {
  Response r;
  const double wd = omega * std::sqrt(1.0 - zeta * zeta);
  const double phi = std::acos(zeta);
  for (int i = 0; i < n; ++i) {
    const double t = window * i / (n - 1);
    r.t.push_back(time_scale * t);
    r.y.push_back(amplitude * (1.0 - std::exp(-zeta * omega * t) / std::sqrt(1.0 - zeta * zeta) *
                                         std::sin(wd * t + phi)));
  }
  return r;
}

StepEvaluation evaluate(const Response& r, double amplitude, double window) {
  uslc::SampledResponse s;
  s.t = r.t;
  s.y = r.y;
  s.amplitude = amplitude;
  s.duration = window;
  return uslc::evaluate_response(s, uslc::EvaluationOptions{});
}

Features features_of(const StepEvaluation& e, bool diverged, const PidGains& g,
                     const FeatureContext& c) {
  Features f;
  uslc::compute_features(e, diverged, g, c, f);
  return f;
}

FeatureContext context(double time_scale, double amplitude, double window) {
  FeatureContext c;
  c.target.rise_time *= time_scale;
  c.target.settling_time *= time_scale;
  c.window = window * time_scale;
  c.amplitude = amplitude;
  return c;
}

TEST(Features, UniqueNamesOnePerFeature) {
  const auto& names = uslc::feature_names();
  EXPECT_EQ(names.size(), static_cast<std::size_t>(kFeatureCount));
  std::set<std::string_view> unique(names.begin(), names.end());
  EXPECT_EQ(unique.size(), names.size());
  for (const auto n : names) EXPECT_FALSE(n.empty());
  EXPECT_EQ(names[0], "paper_overshoot");
  EXPECT_EQ(names[11], "diverged");
}

TEST(Features, KnownValuesOfTheGainShape) {
  const Response r = second_order(0.5, 100.0, 1.0, 0.2, 2001);
  const StepEvaluation e = evaluate(r, 1.0, 0.2);
  const FeatureContext c = context(1.0, 1.0, 0.2);
  const double t_star = c.target.settling_time;  // 0.021 s
  const Features f = features_of(e, false, {2.0, 1.0, 0.5, 100.0}, c);
  EXPECT_NEAR(f[8], std::log(2.0 / t_star), 1e-12);   // Ti = Kp/Ki
  EXPECT_NEAR(f[9], std::log(0.25 / t_star), 1e-12);  // Td = Kd/Kp
  EXPECT_NEAR(f[10], std::log(100.0 * t_star), 1e-12);
  EXPECT_EQ(f[11], 0.0);
  // The response's own indicators: zeta = 0.5 overshoots by exp(-pi zeta/sqrt(1-zeta^2)) = 16.3 %.
  EXPECT_NEAR(f[4], std::exp(-M_PI * 0.5 / std::sqrt(0.75)), 2e-3);
  EXPECT_NEAR(f[0], f[4], 2e-3);  // the response has settled: both overshoots agree
  EXPECT_NEAR(f[2], std::log(*e.paper.rise_time / c.target.rise_time), 1e-12);
  EXPECT_NEAR(f[7], std::log(e.integral.iae / t_star), 1e-12);
  // Without integral action Ti is infinite, without derivative Td is zero: the clamp ends.
  const Features pi_only = features_of(e, false, {2.0, 0.0, 0.0, 100.0}, c);
  EXPECT_EQ(pi_only[8], kLog);
  EXPECT_EQ(pi_only[9], -kLog);
}

TEST(Features, KnownValuesOfTheShape) {
  // zeta = 0.5, omega = 100: first peak at pi / wd, five error sign changes in 0.2 s.
  const Response r = second_order(0.5, 100.0, 1.0, 0.2, 2001);
  StepEvaluation e = evaluate(r, 1.0, 0.2);
  e.shape.u_final = 0.25;  // as if the loop settled with u = 0.25 under Kp = 2: Kp G(0) = 8
  e.shape.u_variation = 3.0;
  const FeatureContext c = context(1.0, 1.0, 0.2);
  const Features f = features_of(e, false, {2.0, 1.0, 0.5, 100.0}, c);
  EXPECT_NEAR(f[12], std::log(8.0), 1e-12);
  EXPECT_NEAR(f[13], std::log(e.shape.y_variation), 1e-12);
  EXPECT_NEAR(f[14], std::log(3.0 / 2.0), 1e-12);
  const double wd = 100.0 * std::sqrt(0.75);
  EXPECT_NEAR(f[15], std::log(M_PI / wd / c.target.settling_time), 3e-3);
  EXPECT_NEAR(f[16], 0.5, 1e-12);
  // An integrating plant settles with u = 0: an infinite DC loop gain, the upper end.
  e.shape.u_final = 0.0;
  EXPECT_EQ(features_of(e, false, {2.0, 1.0, 0.5, 100.0}, c)[12], kLog);
}

TEST(Features, NotReachedTimesCountAsTheWindow) {
  // y settles at half the step: y* and 0.95 y* are never reached.
  Response r;
  for (int i = 0; i < 1001; ++i) {
    r.t.push_back(0.001 * i);
    r.y.push_back(0.5 * (1.0 - std::exp(-50.0 * r.t.back())));
  }
  const StepEvaluation e = evaluate(r, 1.0, 1.0);
  ASSERT_FALSE(e.paper.rise_time.has_value());
  ASSERT_FALSE(e.paper.settling_time.has_value());
  const FeatureContext c = context(1.0, 1.0, 1.0);
  const Features f = features_of(e, false, {1.0, 1.0, 0.1, 100.0}, c);
  EXPECT_NEAR(f[2], std::log(1.0 / c.target.rise_time), 1e-12);
  EXPECT_NEAR(f[3], std::log(1.0 / c.target.settling_time), 1e-12);
  EXPECT_NEAR(f[1], 0.5, 1e-6);  // phi_e / amplitude
  expect_finite_in_range(f);
}

TEST(Features, DivergedTakesTheEndsOfTheRanges) {
  const Response r = second_order(0.5, 100.0, 1.0, 0.2, 2001);
  const StepEvaluation e = evaluate(r, 1.0, 0.2);
  const FeatureContext c = context(1.0, 1.0, 0.2);
  const Features f = features_of(e, true, {2.0, 1.0, 0.5, 100.0}, c);
  EXPECT_EQ(f[0], 5.0);
  EXPECT_EQ(f[1], -5.0);
  EXPECT_EQ(f[4], 5.0);
  EXPECT_NEAR(f[5], std::log(0.2 / c.target.settling_time), 1e-12);
  EXPECT_EQ(f[6], 5.0);
  EXPECT_EQ(f[7], kLog);
  EXPECT_EQ(f[11], 1.0);
  expect_finite_in_range(f);
}

TEST(Features, AllNaNOrInfiniteInputsGiveFiniteInRangeFeatures) {
  StepEvaluation e{};
  for (const double bad : {nan, inf, -inf}) {
    e.standard = {bad, bad, bad, bad, bad, bad, bad, bad, bad};
    e.paper = {bad, bad, bad, bad};
    e.integral = {bad, bad, bad, bad, bad, bad};
    e.cost = bad;
    for (const bool diverged : {false, true}) {
      const FeatureContext c = context(1.0, 1.0, 0.5);
      expect_finite_in_range(features_of(e, diverged, {bad, bad, bad, bad}, c));
      FeatureContext broken;
      broken.target = {bad, bad, bad, bad};
      broken.window = bad;
      broken.amplitude = bad;
      expect_finite_in_range(features_of(e, diverged, {bad, bad, bad, bad}, broken));
    }
  }
  e.paper.rise_time.reset();
  e.paper.settling_time.reset();
  expect_finite_in_range(features_of(e, false, {}, FeatureContext{}));
}

TEST(Features, RandomPropertyAlwaysFiniteAndInRange) {
  std::mt19937_64 rng(2024);
  const std::array<double, 12> specials = {nan, inf, -inf, 0.0, -0.0, 1e300, -1e300, 1e-300,
                                           -1.0, 1.0, 0.02, 50.0};
  std::normal_distribution<double> normal(0.0, 3.0);
  std::uniform_int_distribution<int> pick(0, 15);
  const auto draw = [&]() {
    const int k = pick(rng);
    return k < 12 ? specials[static_cast<std::size_t>(k)] : std::exp(normal(rng)) * (k % 2 ? 1 : -1);
  };
  for (int trial = 0; trial < 20000; ++trial) {
    StepEvaluation e{};
    e.standard = {draw(), draw(), draw(), draw(), draw(), draw(), draw(), draw(), draw()};
    e.paper.overshoot = draw();
    e.paper.error = draw();
    if (pick(rng) < 12) e.paper.rise_time = draw();
    if (pick(rng) < 12) e.paper.settling_time = draw();
    e.integral = {draw(), draw(), draw(), draw(), draw(), draw()};
    FeatureContext c;
    if (pick(rng) < 4) c.target = {draw(), draw(), draw(), draw()};
    c.window = draw();
    c.amplitude = draw();
    const PidGains g{draw(), draw(), draw(), draw()};
    const Features f = features_of(e, pick(rng) < 3, g, c);
    for (int i = 0; i < kFeatureCount; ++i) {
      const double v = f[static_cast<std::size_t>(i)];
      ASSERT_TRUE(std::isfinite(v)) << "trial " << trial << " feature " << i;
      ASSERT_GE(v, kRanges[static_cast<std::size_t>(i)].lo) << "trial " << trial << " feature " << i;
      ASSERT_LE(v, kRanges[static_cast<std::size_t>(i)].hi) << "trial " << trial << " feature " << i;
    }
  }
}

TEST(Features, ScaleFreeInTime) {
  // Stretching time by k (plant k times slower, target times and window k times longer, gains
  // with Ti, Td times k and N / k) leaves every feature unchanged.
  const double window = 0.25;
  const PidGains g{3.0, 40.0, 0.02, 500.0};
  const Response base = second_order(0.4, 120.0, 1.0, window, 2501);
  const Features f1 = features_of(evaluate(base, 1.0, window), false, g, context(1.0, 1.0, window));
  expect_finite_in_range(f1);
  for (const double k : {1e-3, 0.05, 0.5, 3.0, 40.0, 1e3}) {
    const Response scaled = second_order(0.4, 120.0, 1.0, window, 2501, k);
    const PidGains gk{g.kp, g.ki / k, g.kd * k, g.n / k};
    const Features fk =
        features_of(evaluate(scaled, 1.0, window * k), false, gk, context(k, 1.0, window));
    for (int i = 0; i < kFeatureCount; ++i) {
      EXPECT_NEAR(fk[static_cast<std::size_t>(i)], f1[static_cast<std::size_t>(i)], 1e-9)
          << "feature " << i << " k " << k;
    }
  }
}

TEST(Features, ScaleFreeInAmplitude) {
  // Scaling the response and the reference step by a (either sign) changes no feature.
  const double window = 0.25;
  const PidGains g{3.0, 40.0, 0.02, 500.0};
  const Features f1 = features_of(evaluate(second_order(0.4, 120.0, 1.0, window, 2501), 1.0, window),
                                  false, g, context(1.0, 1.0, window));
  for (const double a : {1e-3, 0.2, 7.0, 1e4, -1.0, -2.5}) {
    const Features fa =
        features_of(evaluate(second_order(0.4, 120.0, a, window, 2501), a, window), false, g,
                    context(1.0, a, window));
    for (int i = 0; i < kFeatureCount; ++i) {
      EXPECT_NEAR(fa[static_cast<std::size_t>(i)], f1[static_cast<std::size_t>(i)], 1e-9)
          << "feature " << i << " amplitude " << a;
    }
  }
}

TEST(Features, ComputeIsNoexceptAndAllocationFree) {
  const Response r = second_order(0.5, 100.0, 1.0, 0.2, 2001);
  const StepEvaluation e = evaluate(r, 1.0, 0.2);
  const FeatureContext c = context(1.0, 1.0, 0.2);
  Features f{};
  static_assert(noexcept(uslc::compute_features(e, false, PidGains{}, c, f)));
  double sum = 0.0;
  uslc::test::AllocationCounter counter;
  for (int i = 0; i < 10000; ++i) {
    uslc::compute_features(e, i % 7 == 0, {1.0 + i, 1.0, 0.1, 100.0}, c, f);
    sum += f[8];
  }
  EXPECT_EQ(counter.count(), 0u);
  EXPECT_TRUE(std::isfinite(sum));
}

}  // namespace
