// Cost J = sqrt(H), eq. (4)-(5), and step norms, eq. (3a)-(3c): hand-computed values, the
// not-reached convention, the diverged penalty, scale invariance of the relative cost.

#include <gtest/gtest.h>

#include <array>
#include <cmath>
#include <cstdlib>
#include <limits>
#include <new>
#include <random>
#include <stdexcept>
#include <string>
#include <vector>

#include "support/alloc_counter.hpp"
#include "support/analytic.hpp"
#include "uslc/metrics/cost.hpp"
#include "uslc/metrics/paper_indicators.hpp"


namespace {

using uslc::test::second_order;

using uslc::CostOptions;
using uslc::CostScale;
using uslc::kDivergedPenalty;
using uslc::paper_cost;
using uslc::PaperIndicators;
using uslc::step_norm;
using uslc::StepNorm;

constexpr double kNan = std::numeric_limits<double>::quiet_NaN();
constexpr double kInf = std::numeric_limits<double>::infinity();

TEST(Cost, HandComputedAbsolute) {
  const PaperIndicators p{0.1, 0.05, 0.05, 0.03};
  // d = [0.0055-0.1, 0.01-0.05, 0.034-0.05, 0.021-0.03] = [-0.0945, -0.04, -0.016, -0.009]
  // H = 0.6*0.00893025 + 0.3*0.0016 + 0.2*0.000256 + 0.3*0.000081 = 0.00591365
  EXPECT_NEAR(paper_cost(p, {}), std::sqrt(0.00591365), 1e-15);
  // At the target the cost is zero.
  EXPECT_EQ(paper_cost(PaperIndicators{0.0055, 0.01, 0.034, 0.021}, {}), 0.0);
  // Custom weights and target.
  CostOptions o;
  o.weights = {1.0, 0.0, 0.0, 2.0};
  o.target = {0.0, 0.0, 1.0, 1.0};
  EXPECT_NEAR(paper_cost(PaperIndicators{0.3, 9.0, 7.0, 2.0}, o), std::sqrt(0.09 + 2.0), 1e-15);
}

TEST(Cost, HandComputedRelative) {
  CostOptions o;
  o.scale = CostScale::relative;
  o.amplitude = 4.0;
  const PaperIndicators p{0.1, 0.2, 0.068, 0.0105};
  // d = [0.0055-0.1, 0.01-0.2/4, 1-0.068/0.034, 1-0.0105/0.021] = [-0.0945, -0.04, -1, 0.5]
  const double h = 0.6 * 0.0945 * 0.0945 + 0.3 * 0.04 * 0.04 + 0.2 * 1.0 + 0.3 * 0.25;
  EXPECT_NEAR(paper_cost(p, o), std::sqrt(h), 1e-12);
}

TEST(Cost, NotReachedTimeCountsAsWindow) {
  CostOptions o;
  o.window = 2.0;
  const PaperIndicators missing{0.0, 0.02, std::nullopt, 0.5};
  const PaperIndicators at_window{0.0, 0.02, 2.0, 0.5};
  EXPECT_EQ(paper_cost(missing, o), paper_cost(at_window, o));
  const PaperIndicators both_missing{0.0, 0.02, std::nullopt, std::nullopt};
  EXPECT_EQ(paper_cost(both_missing, o), paper_cost(PaperIndicators{0.0, 0.02, 2.0, 2.0}, o));
  // Without a window the convention is undefined: rejected, not silently zero.
  EXPECT_THROW(paper_cost(missing, CostOptions{}), std::invalid_argument);
  // Reached times need no window.
  EXPECT_NO_THROW(paper_cost(at_window, CostOptions{}));
}

TEST(Cost, DivergedIsFiniteAndWorseThanConverged) {
  CostOptions o;
  o.window = 100.0;
  // A bad but converged response: 1000 % overshoot, error 5, times at the window.
  const double bad = paper_cost(PaperIndicators{10.0, 5.0, std::nullopt, std::nullopt}, o);
  for (const PaperIndicators d :
       {PaperIndicators{kNan, kNan, 0.01, 0.01},
        PaperIndicators{kInf, -kInf, std::nullopt, std::nullopt},
        PaperIndicators{kNan, 0.01, 0.034, 0.021}, PaperIndicators{0.0055, -kInf, 0.034, 0.021}}) {
    const double j = paper_cost(d, o);
    EXPECT_TRUE(std::isfinite(j));
    EXPECT_GT(j, bad);
    EXPECT_GE(j, std::sqrt(0.3) * kDivergedPenalty * (1.0 - 1e-15));
  }
  // Deviations beyond the penalty are capped: a finite huge error equals the diverged one.
  EXPECT_EQ(paper_cost(PaperIndicators{0.0055, -1e30, 0.034, 0.021}, o),
            paper_cost(PaperIndicators{0.0055, -kInf, 0.034, 0.021}, o));
  const double all = paper_cost(PaperIndicators{kNan, kNan, kNan, kNan}, o);
  EXPECT_NEAR(all, std::sqrt(0.6 + 0.3 + 0.2 + 0.3) * kDivergedPenalty, 1e-6);
}

TEST(Cost, RelativeCostIsInvariantToTimeAndAmplitudeScaling) {
  // y_k(t) = A y(t/k) sampled at t = k*dt*i: the same samples on a stretched time axis.
  const std::size_t n = 20001;
  const double dt = 1e-3;
  for (const double zeta : {0.3, 0.6}) {
    double reference = -1.0, reference_abs = -1.0;
    bool absolute_changed = false;
    for (const double k : {1.0, 10.0, 1e-3, 250.0}) {
      for (const double amp : {1.0, -3.0, 1e4}) {
        std::vector<double> t(n), y(n);
        for (std::size_t i = 0; i < n; ++i) {
          t[i] = k * dt * static_cast<double>(i);
          y[i] = amp * 0.98 * second_order(zeta, 8.0, dt * static_cast<double>(i));
        }
        const PaperIndicators p = uslc::paper_indicators(t, y, 0.0, amp);
        CostOptions o;
        o.scale = CostScale::relative;
        o.target.rise_time *= k;
        o.target.settling_time *= k;
        o.window = t.back();
        o.amplitude = amp;  // signed: a mirrored step has the mirrored error
        const double j = paper_cost(p, o);
        CostOptions a = o;
        a.scale = CostScale::absolute;
        const double j_abs = paper_cost(p, a);
        if (reference < 0.0) {
          reference = j;
          reference_abs = j_abs;
        } else {
          EXPECT_NEAR(j, reference, 1e-9 * reference) << "k = " << k << ", amp = " << amp;
          absolute_changed |= std::abs(j_abs - reference_abs) > 1e-3 * reference_abs;
        }
      }
    }
    EXPECT_GT(reference, 0.0);
    EXPECT_TRUE(absolute_changed);  // the paper's absolute cost is not scale-free
  }
}

TEST(Cost, RandomizedNonNegativeAndMonotone) {
  std::mt19937_64 rng(3);
  std::uniform_real_distribution<double> v(-2.0, 2.0), w(0.0, 1.0), grow(1.0, 3.0);
  for (int trial = 0; trial < 500; ++trial) {
    CostOptions o;
    o.weights = {w(rng), w(rng), w(rng), w(rng)};
    o.scale = trial % 2 ? CostScale::relative : CostScale::absolute;
    o.amplitude = 0.5 + w(rng);
    std::array<double, 4> dev{v(rng), v(rng), v(rng), v(rng)};
    // Build indicators from the deviations so each one can be scaled on its own.
    const auto make = [&o](const std::array<double, 4>& d) {
      const auto& tg = o.target;
      if (o.scale == CostScale::absolute)
        return PaperIndicators{tg.overshoot - d[0], tg.error - d[1], tg.rise_time - d[2],
                               tg.settling_time - d[3]};
      return PaperIndicators{tg.overshoot - d[0], (tg.error - d[1]) * o.amplitude,
                             tg.rise_time * (1.0 - d[2]), tg.settling_time * (1.0 - d[3])};
    };
    const double j = paper_cost(make(dev), o);
    const auto& wt = o.weights;
    EXPECT_GE(j, 0.0);
    EXPECT_NEAR(j * j,
                wt.a * dev[0] * dev[0] + wt.b * dev[1] * dev[1] + wt.c * dev[2] * dev[2] +
                    wt.d * dev[3] * dev[3],
                1e-9);
    for (std::size_t i = 0; i < 4; ++i) {
      std::array<double, 4> larger = dev;
      larger[i] *= grow(rng);
      EXPECT_GE(paper_cost(make(larger), o), j * (1.0 - 1e-12)) << "component " << i;
    }
  }
}

TEST(Cost, ResidualsAreTheWeightedSignedDeviationsWhoseNormIsJ) {
  // Hand values: absolute scale, the paper's target and weights.
  const auto r = uslc::paper_cost_residuals(PaperIndicators{0.1, 0.05, 0.05, 0.03}, {});
  EXPECT_NEAR(r[0], std::sqrt(0.6) * (0.0055 - 0.1), 1e-15);
  EXPECT_NEAR(r[1], std::sqrt(0.3) * (0.01 - 0.05), 1e-15);
  EXPECT_NEAR(r[2], std::sqrt(0.2) * (0.034 - 0.05), 1e-15);
  EXPECT_NEAR(r[3], std::sqrt(0.3) * (0.021 - 0.03), 1e-15);
  // Randomized: |r| == J, including not-reached times, capped and non-finite indicators.
  std::mt19937_64 rng(11);
  std::uniform_real_distribution<double> v(-3.0, 3.0), w(0.0, 2.0);
  for (int trial = 0; trial < 500; ++trial) {
    CostOptions o;
    o.weights = {w(rng), w(rng), w(rng), w(rng)};
    o.scale = trial % 2 ? CostScale::relative : CostScale::absolute;
    o.window = 5.0;
    o.amplitude = trial % 3 ? 1.5 : -0.5;
    PaperIndicators p{v(rng), v(rng), std::abs(v(rng)), std::abs(v(rng))};
    if (trial % 5 == 0) p.rise_time.reset();
    if (trial % 7 == 0) p.overshoot = kNan;
    if (trial % 11 == 0) p.error = 1e9;
    const auto res = uslc::paper_cost_residuals(p, o);
    double n2 = 0.0;
    for (double x : res) n2 += x * x;
    EXPECT_NEAR(std::sqrt(n2), paper_cost(p, o), 1e-12 * (1.0 + paper_cost(p, o))) << trial;
  }
  // A non-finite indicator counts as the positive penalty, a huge one keeps its sign.
  CostOptions o;
  o.weights = {1.0, 1.0, 0.0, 0.0};
  const auto capped = uslc::paper_cost_residuals(PaperIndicators{kNan, 1e9, 0.034, 0.021}, o);
  EXPECT_EQ(capped[0], kDivergedPenalty);
  EXPECT_EQ(capped[1], -kDivergedPenalty);
  EXPECT_THROW(uslc::paper_cost_residuals(PaperIndicators{0.0, 0.0, std::nullopt, 0.1}, {}),
               std::invalid_argument);  // not reached and no window
}

TEST(Cost, RejectsBadOptions) {
  const PaperIndicators p{0.0, 0.0, 0.1, 0.1};
  const auto rejects = [&p](const CostOptions& o, const std::string& fragment) {
    try {
      paper_cost(p, o);
      ADD_FAILURE() << "no exception for " << fragment;
    } catch (const std::invalid_argument& e) {
      EXPECT_NE(std::string(e.what()).find(fragment), std::string::npos) << e.what();
    }
  };
  CostOptions o;
  o.weights.c = -0.1;
  rejects(o, "weights.c");
  o = {};
  o.weights.a = kNan;
  rejects(o, "weights.a");
  o = {};
  o.target.error = kInf;
  rejects(o, "target.error");
  o = {};
  o.amplitude = 0.0;
  rejects(o, "amplitude");
  o = {};
  o.window = -1.0;
  rejects(o, "window");
  o = {};
  o.scale = CostScale::relative;
  o.target.rise_time = 0.0;
  rejects(o, "target.rise_time");
  o = {};
  o.target.rise_time = 0.0;  // fine for the absolute scale
  EXPECT_NO_THROW(paper_cost(p, o));
}

TEST(Cost, StepNormHandValues) {
  EXPECT_DOUBLE_EQ(step_norm({3.0, -4.0, 12.0}, StepNorm::sum), 11.0);
  EXPECT_DOUBLE_EQ(step_norm({3.0, -4.0, 12.0}, StepNorm::mixed), 17.0);      // 5 + 12
  EXPECT_DOUBLE_EQ(step_norm({3.0, -4.0, 12.0}, StepNorm::euclidean), 13.0);  // sqrt(169)
  EXPECT_DOUBLE_EQ(step_norm({3.0, 4.0, -2.0}, StepNorm::mixed), 3.0);        // 5 - 2
  EXPECT_DOUBLE_EQ(step_norm({-1.0, -2.0, -3.0}, StepNorm::sum), -6.0);
  EXPECT_EQ(step_norm({0.0, 0.0, 0.0}, StepNorm::euclidean), 0.0);
  EXPECT_TRUE(std::isnan(step_norm({kNan, 0.0, 0.0}, StepNorm::euclidean)));
}

TEST(Cost, AllocationFree) {
  CostOptions o;
  o.window = 1.0;
  const uslc::test::AllocationCounter allocations;
  const double j = paper_cost(PaperIndicators{0.1, 0.02, std::nullopt, 0.01}, o);
  const double s = step_norm({1.0, 2.0, 2.0}, StepNorm::euclidean);
  EXPECT_EQ(allocations.count(), 0u);
  EXPECT_GT(j, 0.0);
  EXPECT_DOUBLE_EQ(s, 3.0);
}

}  // namespace
