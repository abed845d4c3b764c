// Measurement noise: its estimate from the data, the denoised response (exact on quadratics,
// unchanged without noise), and the indicators of evaluate_response under noise against the
// noise-free ones (randomized over seeds, tolerances stated where they are checked).

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <optional>
#include <random>
#include <stdexcept>
#include <vector>

#include "support/analytic.hpp"
#include "uslc/metrics/evaluation.hpp"
#include "uslc/metrics/noise.hpp"

namespace {

using uslc::test::second_order;
using uslc::test::time_grid;

//! The step response of a second-order loop (zeta 0.5, wn 10 rad/s: 16 % overshoot, rises in
//! 0.24 s) on a 2 s window of 4001 samples, as the paper's G1 case records it.
struct Response {
  std::vector<double> t = time_grid(5e-4, 2.0);
  std::vector<double> y;
  Response() {
    for (const double x : t) y.push_back(second_order(0.5, 10.0, x));
  }
};

std::vector<double> with_noise(const std::vector<double>& y, double sigma, unsigned seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> noise(0.0, sigma);
  std::vector<double> out = y;
  for (double& v : out) v += noise(rng);
  return out;
}

uslc::StepEvaluation evaluate(const std::vector<double>& t, const std::vector<double>& y) {
  uslc::SampledResponse r{t, y, {}, 0.0, 1.0, 0.0, false};
  uslc::EvaluationOptions options;
  options.cost.scale = uslc::CostScale::relative;
  options.cost.target = {0.02, 0.01, 0.3, 0.2};
  return evaluate_response(r, options);
}

TEST(NoiseEstimate, RecoversTheStdOfWhiteNoiseOnASmoothResponse) {
  const Response clean;
  for (const double sigma : {1e-3, 1e-2, 3e-2}) {
    for (unsigned seed = 1; seed <= 10; ++seed) {
      // The MAD of 4000 differences: a relative standard error of about 2 %; 8 % is 4 of them.
      EXPECT_NEAR(uslc::estimate_noise_std(with_noise(clean.y, sigma, seed)), sigma, 0.08 * sigma)
          << "sigma " << sigma << " seed " << seed;
    }
  }
}

TEST(NoiseEstimate, ANoiseFreeResponseEstimatesFarBelowTheThreshold) {
  const Response clean;
  EXPECT_LT(uslc::estimate_noise_std(clean.y), 1e-3 * uslc::kNoiseThreshold);
  // A kink (the step) and a constant stretch do not read as noise.
  std::vector<double> ramp(1000, 0.0);
  for (std::size_t k = 500; k < ramp.size(); ++k) ramp[k] = 1e-3 * static_cast<double>(k - 500);
  EXPECT_EQ(uslc::estimate_noise_std(ramp), 0.0);
  EXPECT_EQ(uslc::estimate_noise_std(std::vector<double>{1.0, 2.0, 3.0}), 0.0);
}

TEST(Denoise, IsExactOnItsPolynomialsAndLeavesCleanOrBrokenDataAlone) {
  std::vector<double> line(300);
  for (std::size_t k = 0; k < line.size(); ++k) line[k] = 0.3 + 0.01 * double(k);
  const std::vector<double> l = uslc::denoise(line, {.noise_std = 0.01}).y;  // degree 1
  for (std::size_t k = 0; k + 1 < line.size(); ++k) ASSERT_NEAR(l[k], line[k], 1e-9) << k;
  std::vector<double> q(500);
  for (std::size_t k = 0; k < q.size(); ++k) q[k] = 0.3 + 0.01 * k - 2e-5 * double(k) * double(k);
  const std::vector<double> d = uslc::denoise(q, {.noise_std = 0.01, .degree = 2}).y;
  for (std::size_t k = 0; k + 1 < q.size(); ++k) ASSERT_NEAR(d[k], q[k], 1e-9) << k;
  // The end value is a tail mean, which ICI keeps short on this curve (it falls by sigma per
  // sample at the end): within gamma (3) sigma and a half.
  EXPECT_NEAR(d.back(), q.back(), 0.035);
  EXPECT_EQ(uslc::denoise(q, {.noise_std = 0.0}).y, q);
  std::vector<double> broken = q;
  broken[100] = std::numeric_limits<double>::quiet_NaN();
  const std::vector<double> b = uslc::denoise(broken, {.noise_std = 0.01}).y;
  EXPECT_TRUE(std::isnan(b[100]));
  EXPECT_EQ(b[99], q[99]);
}

TEST(LocalQuadratic, IsExactOnAParabolaAndCrossesWhereItDoes) {
  // y = 2 + 0.5 x - 0.01 x^2 about k = 100 (x = j - 100): exact whatever width ICI chooses.
  std::vector<double> y(300);
  for (std::size_t j = 0; j < y.size(); ++j) {
    const double x = double(j) - 100.0;
    y[j] = 2.0 + 0.5 * x - 0.01 * x * x;
  }
  const uslc::LocalQuadratic q = uslc::local_quadratic(y, 100, {.noise_std = 0.01});
  EXPECT_NEAR(q.a, 2.0, 1e-9);
  EXPECT_NEAR(q.b, 0.5, 1e-10);
  EXPECT_NEAR(q.c, -0.01, 1e-12);
  EXPECT_LE(q.from, -1.0);
  EXPECT_GE(q.to, 1.0);
  // 2 + 0.5 x - 0.01 x^2 = 2.24: x^2 - 50 x + 24 = 0, roots 0.4842 and 49.516 (nearest: the first).
  const std::optional<double> x = q.crossing(2.24);
  ASSERT_TRUE(x);
  EXPECT_NEAR(*x, 25.0 - std::sqrt(625.0 - 24.0), 1e-9);
  EXPECT_FALSE(q.crossing(1e6));  // above the vertex (8.25): never crossed
  const uslc::LocalQuadratic flat{1.0, 0.0, 0.0, 0.0, -5.0, 5.0};
  EXPECT_FALSE(flat.crossing(2.0));
  const uslc::LocalQuadratic line{1.0, 0.1, 0.0, 0.0, -5.0, 5.0};
  EXPECT_NEAR(*line.crossing(1.3), 3.0, 1e-12);
  EXPECT_FALSE(line.crossing(2.0));  // at x = 10, outside its window
  EXPECT_THROW(uslc::local_quadratic(y, 300, {.noise_std = 0.01}), std::invalid_argument);
  EXPECT_THROW(uslc::local_quadratic(y, 10, {.noise_std = 0.0}), std::invalid_argument);
}

TEST(Denoise, RemovesMostOfTheNoiseAndKeepsThePeak) {
  const Response clean;
  const double sigma = 0.01;
  for (unsigned seed = 1; seed <= 10; ++seed) {
    const std::vector<double> d =
        uslc::denoise(with_noise(clean.y, sigma, seed), {.noise_std = sigma}).y;
    double sq = 0.0;
    for (std::size_t k = 0; k < d.size(); ++k) sq += (d[k] - clean.y[k]) * (d[k] - clean.y[k]);
    // Smoothing over tens to hundreds of samples: the rms error 0.3 sigma or less (measured
    // 0.27 at most).
    EXPECT_LT(std::sqrt(sq / d.size()), 0.3 * sigma) << seed;
    const double peak = *std::max_element(d.begin(), d.end());
    const double true_peak = *std::max_element(clean.y.begin(), clean.y.end());
    EXPECT_NEAR(peak, true_peak, sigma) << seed;  // the raw maximum is about 3 sigma high
    EXPECT_NEAR(d.back(), clean.y.back(), 0.25 * sigma) << seed;
  }
}

TEST(EvaluateResponse, ANoiseFreeResponseIsReadAsItIs) {
  const Response clean;
  const uslc::StepEvaluation e = evaluate(clean.t, clean.y);
  EXPECT_FALSE(e.denoised);
  const uslc::PaperIndicators p = uslc::paper_indicators(clean.t, clean.y, 0.0, 1.0);
  EXPECT_EQ(e.paper.overshoot, p.overshoot);
  EXPECT_EQ(e.paper.error, p.error);
  EXPECT_EQ(e.paper.rise_time, p.rise_time);
  EXPECT_EQ(e.paper.settling_time, p.settling_time);
}

TEST(EvaluateResponse, IndicatorsUnderNoiseStayNearTheNoiseFreeOnes) {
  const Response clean;
  const uslc::StepEvaluation truth = evaluate(clean.t, clean.y);
  for (const double sigma : {0.01, 0.03}) {
    double raw_sq = 0.0, denoised_sq = 0.0;  // of the overshoot's errors
    for (unsigned seed = 1; seed <= 10; ++seed) {
      SCOPED_TRACE("sigma " + std::to_string(sigma) + " seed " + std::to_string(seed));
      const std::vector<double> noisy = with_noise(clean.y, sigma, seed);
      const uslc::StepEvaluation e = evaluate(clean.t, noisy);
      EXPECT_TRUE(e.denoised);
      EXPECT_NEAR(e.noise_std, sigma, 0.08 * sigma);
      // The peak is one quadratic's vertex: within 0.75 sigma (its noise; the local line, before
      // it, was low by up to 0.7 sigma).
      EXPECT_NEAR(e.paper.overshoot, truth.paper.overshoot, 0.75 * sigma);
      EXPECT_NEAR(e.paper.error, truth.paper.error, 0.25 * sigma);
      ASSERT_TRUE(e.paper.rise_time && e.paper.settling_time);
      // The crossings: y rises at about 5 /s through y* and 7 /s through 0.95, so sigma moves
      // a sample's crossing by sigma / slope (the first of many noisy samples, more); the
      // denoised one stays within 1.5 times that (measured: 1.2 at most, over 30 seeds).
      EXPECT_NEAR(*e.paper.rise_time, *truth.paper.rise_time, 1.5 * sigma / 5.0);
      EXPECT_NEAR(*e.paper.settling_time, *truth.paper.settling_time, 1.5 * sigma / 7.0);
      EXPECT_NEAR(e.cost, truth.cost, 0.1 * truth.cost);
      const uslc::PaperIndicators raw = uslc::paper_indicators(clean.t, noisy, 0.0, 1.0);
      raw_sq += std::pow(raw.overshoot - truth.paper.overshoot, 2);
      denoised_sq += std::pow(e.paper.overshoot - truth.paper.overshoot, 2);
    }
    // The raw samples' reads, for scale: the peak sample is about 3 sigma high.
    EXPECT_LT(denoised_sq, raw_sq / 4.0) << sigma;
  }
}

}  // namespace

namespace {

TEST(EvaluateResponse, ALoopThatCreepsUpToTheSetpointDoesNotReachItUnderNoise) {
  // 1 - exp(-t) over 20 s ends 2e-9 below y*: never reached, noise-free or not.
  const std::vector<double> t = time_grid(0.01, 20.0);
  std::vector<double> y;
  for (const double x : t) y.push_back(1.0 - std::exp(-x));
  EXPECT_FALSE(evaluate(t, y).paper.rise_time);
  for (unsigned seed = 1; seed <= 10; ++seed) {
    const uslc::StepEvaluation e = evaluate(t, with_noise(y, 0.01, seed));
    ASSERT_TRUE(e.denoised);
    EXPECT_FALSE(e.paper.rise_time) << seed << ": " << *e.paper.rise_time;
    ASSERT_TRUE(e.paper.settling_time);  // 0.95 is passed at ln 20 = 3.0 s, steeply
    EXPECT_NEAR(*e.paper.settling_time, std::log(20.0), 0.01 / 0.05);
  }
}

}  // namespace

namespace {

TEST(EvaluateResponse, AMonotoneResponseShowsNoOvershootUnderNoise) {
  // 1 - (1 + t) exp(-t): critically damped, no overshoot; its knee into the final value is
  // where a local quadratic would bulge.
  const std::vector<double> t = time_grid(0.05, 60.0);
  std::vector<double> y;
  for (const double x : t) y.push_back(1.0 - (1.0 + x) * std::exp(-x));
  for (unsigned seed = 1; seed <= 10; ++seed) {
    const uslc::StepEvaluation e = evaluate(t, with_noise(y, 0.03, seed));
    EXPECT_LT(e.paper.overshoot, 0.3 * 0.03) << seed;  // the raw samples: about 3 sigma
    EXPECT_FALSE(e.paper.rise_time) << seed;
  }
}

}  // namespace

namespace {

// The reads of a hump are unbiased: the mean over seeds of each indicator's error is a small
// part of its spread. A line's local mean read the peak of a 2.5 % overshoot 0.4 % of the step
// low and the crossings late (what made the tuner learn loops livelier than it read them).
TEST(EvaluateResponse, AHumpIsReadWithoutBias) {
  for (const double zeta : {0.5, 0.76}) {  // 16 % and 2.5 % overshoot
    const std::vector<double> t = time_grid(0.01, 10.0);
    std::vector<double> y;
    for (const double x : t) y.push_back(second_order(zeta, 2.0, x));
    const uslc::StepEvaluation truth = evaluate(t, y);
    for (const double sigma : {0.01, 0.03}) {
      double os = 0.0, rise = 0.0, settle = 0.0, os_sq = 0.0, rise_sq = 0.0;
      constexpr int kSeeds = 40;
      for (unsigned seed = 1; seed <= kSeeds; ++seed) {
        const uslc::StepEvaluation e = evaluate(t, with_noise(y, sigma, seed));
        ASSERT_TRUE(e.paper.rise_time && e.paper.settling_time) << seed;
        os += e.paper.overshoot - truth.paper.overshoot;
        os_sq += std::pow(e.paper.overshoot - truth.paper.overshoot, 2);
        rise += *e.paper.rise_time - *truth.paper.rise_time;
        rise_sq += std::pow(*e.paper.rise_time - *truth.paper.rise_time, 2);
        settle += *e.paper.settling_time - *truth.paper.settling_time;
      }
      SCOPED_TRACE("zeta " + std::to_string(zeta) + " sigma " + std::to_string(sigma));
      // The peak: the mean error within 3 standard errors of a mean of 40 (0.5 rms; measured
      // 0.08 to 0.13 rms; the line's was 0.96 rms, 0.0034 to 0.0057 low at 1 %).
      EXPECT_LT(std::abs(os / kSeeds), 0.5 * std::sqrt(os_sq / kSeeds));
      // The crossings stay a little late (measured 0.4 to 1.6 % of the time at 1 %, up to 4.8 %
      // at 3 %; the line's 1.3 to 2.9 % and up to 9.1 %).
      const double tolerance = sigma < 0.02 ? 0.02 : 0.06;
      EXPECT_LT(std::abs(rise / kSeeds), tolerance * *truth.paper.rise_time);
      EXPECT_LT(std::abs(settle / kSeeds), tolerance * *truth.paper.settling_time);
      EXPECT_LT(std::sqrt(rise_sq / kSeeds), 0.1 * *truth.paper.rise_time);
    }
  }
}

}  // namespace
