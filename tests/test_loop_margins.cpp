// The stability margins of a PID loop on a model: analytic loops (a third-order lag under P,
// an integrator with a delay), the stability boundary of a delayed loop, the inequalities that
// tie the margins to Ms, and the refusals.

#include <gtest/gtest.h>

#include <cmath>
#include <numbers>
#include <random>
#include <stdexcept>

#include "uslc/analysis/loop_margins.hpp"
#include "uslc/analysis/loop_sensitivity.hpp"
#include "uslc/plant/transfer_function.hpp"

namespace uslc {
namespace {

constexpr double kPi = std::numbers::pi;
constexpr double kDegrees = 180.0 / kPi;

PidGains p_only(double kp) { return {kp, 0.0, 0.0, 100.0}; }

// L = K/(s+1)^3: each lag gives 60 degrees at w = sqrt(3), where |L| = K/8.
TEST(LoopMargins, ThirdOrderLagUnderProportionalControl) {
  const auto g = parse_transfer_function("1/(s+1)^3");
  const LoopMargins m = loop_margins(g, p_only(2.0));
  EXPECT_TRUE(m.stable);
  EXPECT_NEAR(m.phase_crossover, std::sqrt(3.0), 1e-9);
  EXPECT_NEAR(m.gain_margin, 4.0, 1e-9);
  EXPECT_NEAR(to_decibels(m.gain_margin), 20.0 * std::log10(4.0), 1e-9);
  const double wc = std::sqrt(std::pow(2.0, 2.0 / 3.0) - 1.0);  // 2 / (1 + w^2)^1.5 = 1
  EXPECT_NEAR(m.gain_crossover, wc, 1e-9);
  EXPECT_NEAR(m.phase_margin, 180.0 - 3.0 * std::atan(wc) * kDegrees, 1e-7);
  EXPECT_NEAR(m.delay_margin, m.phase_margin / kDegrees / wc, 1e-7);

  const LoopMargins unstable = loop_margins(g, p_only(10.0));
  EXPECT_FALSE(unstable.stable);
  EXPECT_NEAR(unstable.gain_margin, 0.8, 1e-9);
  EXPECT_LT(unstable.phase_margin, 0.0);
  EXPECT_EQ(unstable.delay_margin, 0.0);
}

// L = K e^{-s}/s: |L| = 1 at w = K, phase -90 - w L degrees; -180 at w = pi/2, where
// |L| = 2K/pi. Stable exactly for K L < pi/2.
TEST(LoopMargins, IntegratorWithDelay) {
  const auto g = parse_transfer_function("exp(-1*s)/s");
  const LoopMargins m = loop_margins(g, p_only(0.5));
  EXPECT_TRUE(m.stable);
  EXPECT_NEAR(m.gain_crossover, 0.5, 1e-9);
  EXPECT_NEAR(m.phase_margin, 90.0 - 0.5 * kDegrees, 1e-7);
  EXPECT_NEAR(m.phase_crossover, kPi / 2.0, 1e-9);
  EXPECT_NEAR(m.gain_margin, kPi, 1e-8);
  EXPECT_NEAR(m.delay_margin, (kPi / 2.0 - 0.5) / 0.5, 1e-8);
  // Either side of K = pi/2 = 1.5708: the all-pass cascade that stands for the delay decides it.
  EXPECT_TRUE(loop_margins(g, p_only(1.55)).stable);
  EXPECT_FALSE(loop_margins(g, p_only(1.59)).stable);
}

TEST(LoopMargins, NoCrossingMeansInfiniteMargins) {
  const LoopMargins m = loop_margins(parse_transfer_function("0.1/(s+1)"), p_only(1.0));
  EXPECT_TRUE(m.stable);
  EXPECT_TRUE(std::isinf(m.gain_margin));
  EXPECT_TRUE(std::isinf(m.phase_margin));
  EXPECT_TRUE(std::isinf(m.delay_margin));
  EXPECT_TRUE(std::isnan(m.gain_crossover));
  EXPECT_TRUE(std::isnan(m.phase_crossover));
  EXPECT_NEAR(m.ms, 1.0, 1e-3);  // |S| -> 1 at high frequency
}

// At the phase crossover |S| = GM/(GM - 1), at the gain crossover |S| = 1/(2 sin(PM/2)), so
// Ms is at least both (Astrom and Murray, Feedback Systems, sec. 12.5). Random PID loops on
// delayed second-order plants, some close to instability (Ms near 100: sharp peaks).
TEST(LoopMargins, MarginsAreBoundedByMsOnRandomLoops) {
  std::mt19937 rng(17);
  std::uniform_real_distribution<double> log_u(-1.0, 1.0);
  int stable_loops = 0;
  for (int trial = 0; trial < 200; ++trial) {
    const double t1 = std::pow(10.0, log_u(rng)), t2 = std::pow(10.0, log_u(rng));
    const double delay = 0.2 * std::pow(10.0, log_u(rng));
    const TransferFunction g =
        TransferFunction::from_coefficients({1.0}, {t1 * t2, t1 + t2, 1.0}, delay);
    const PidGains k{std::pow(10.0, log_u(rng)), std::pow(10.0, log_u(rng)) / t1,
                     0.1 * std::pow(10.0, log_u(rng)) * t2, 20.0 / t2};
    const LoopMargins m = loop_margins(g, k);
    if (!m.stable) continue;
    ++stable_loops;
    if (std::isfinite(m.gain_margin) && m.gain_margin > 1.0) {
      EXPECT_GE(m.ms, m.gain_margin / (m.gain_margin - 1.0) * (1.0 - 1e-9)) << trial;
    }
    if (std::isfinite(m.phase_margin) && m.phase_margin > 0.0) {
      EXPECT_GE(m.ms, 1.0 / (2.0 * std::sin(m.phase_margin / kDegrees / 2.0)) * (1.0 - 1e-9))
          << trial;
    }
    // At least the peak of the loop-sensitivity module's grid (2000 per decade), never far above.
    const double grid_ms = max_sensitivity(g, k, t1 + t2 + delay, 2000);
    EXPECT_GE(m.ms, grid_ms * (1.0 - 1e-9)) << trial;
    EXPECT_LE(m.ms, grid_ms * 1.2) << trial;
  }
  EXPECT_GT(stable_loops, 50);
}

TEST(LoopMargins, RefusesWhatHasNoClosedLoop) {
  EXPECT_THROW(loop_margins(parse_transfer_function("(s+2)/(s+1)"), p_only(1.0)),
               std::invalid_argument);
  EXPECT_THROW(loop_margins(parse_transfer_function("2"), p_only(1.0)), std::invalid_argument);
  EXPECT_THROW(loop_margins(parse_transfer_function("1/(s+1)"), {NAN, 0.0, 0.0, 100.0}),
               std::invalid_argument);
  EXPECT_THROW(loop_margins(parse_transfer_function("1/(s+1)"), {1.0, 0.0, 0.0, 0.0}),
               std::invalid_argument);
}

}  // namespace
}  // namespace uslc
