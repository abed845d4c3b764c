// The runtime's allocation-free ask/tell Nelder–Mead (runtime/nelder_mead.hpp): minimisers of
// analytic functions to stated tolerances, Rosenbrock progress, bounds, the convergence flag,
// eliminated dimensions, bad arguments, no allocation, and the same points as NLopt's
// NLOPT_LN_NELDERMEAD (through uslc::AskTellOptimiser, what the offline tuner refines with).

#include <gtest/gtest.h>

#include <array>
#include <cmath>
#include <random>
#include <vector>

#include "support/alloc_counter.hpp"
#include "uslc/runtime/nelder_mead.hpp"
#include "uslc/tuning/ask_tell.hpp"

namespace {

namespace rt = uslc::runtime;

//! Asks and tells until the optimiser stops or max evaluations; returns the evaluations.
template <class Scalar, int N, class F>
int run(rt::NelderMead<Scalar, N>& nm, F f, int max = 100000) {
  Scalar x[N];
  int k = 0;
  for (; k < max && nm.ask(x); ++k) nm.tell(f(x));
  return k;
}

double bowl(const double* x) {  // minimum 0 at (1, -2, 0.5), unequal curvatures
  return 3.0 * (x[0] - 1.0) * (x[0] - 1.0) + (x[1] + 2.0) * (x[1] + 2.0) +
         10.0 * (x[2] - 0.5) * (x[2] - 0.5) + 0.5 * (x[0] - 1.0) * (x[1] + 2.0);
}

double rosenbrock(const double* x) {
  return 100.0 * (x[1] - x[0] * x[0]) * (x[1] - x[0] * x[0]) + (1.0 - x[0]) * (1.0 - x[0]);
}

TEST(RuntimeNelderMead, QuadraticBowlMinimiser) {
  rt::NelderMead<double, 3> nm;
  const double x0[3] = {0, 0, 0}, lo[3] = {-10, -10, -10}, hi[3] = {10, 10, 10};
  ASSERT_TRUE(nm.begin(x0, lo, hi, 0.5, 1e-7));
  EXPECT_EQ(nm.dimensions(), 3);
  const int evals = run(nm, bowl);
  ASSERT_TRUE(nm.converged());
  EXPECT_LT(evals, 1000);
  double x[3], f;
  ASSERT_TRUE(nm.best(x, &f));
  // Converged at simplex radius 1e-7: the minimiser to 1e-5 (a few radii, curvature ratio 10).
  EXPECT_NEAR(x[0], 1.0, 1e-5);
  EXPECT_NEAR(x[1], -2.0, 1e-5);
  EXPECT_NEAR(x[2], 0.5, 1e-5);
  EXPECT_LT(f, 1e-9);
  EXPECT_LT(nm.size(), 1e-7);
}

TEST(RuntimeNelderMead, QuadraticBowlInFloat) {
  rt::NelderMead<float, 3> nm;
  const float x0[3] = {0, 0, 0}, lo[3] = {-10, -10, -10}, hi[3] = {10, 10, 10};
  ASSERT_TRUE(nm.begin(x0, lo, hi, 0.5f, 1e-3f));
  const auto f = [](const float* x) {
    const double d[3] = {x[0], x[1], x[2]};
    return static_cast<float>(bowl(d));
  };
  run(nm, f);
  ASSERT_TRUE(nm.converged());
  float x[3], v;
  ASSERT_TRUE(nm.best(x, &v));
  EXPECT_NEAR(x[0], 1.0f, 1e-2f);
  EXPECT_NEAR(x[1], -2.0f, 1e-2f);
  EXPECT_NEAR(x[2], 0.5f, 1e-2f);
}

// From the classic start (-1.2, 1), f = 24.2: Nelder–Mead follows the banana valley to (1, 1).
TEST(RuntimeNelderMead, RosenbrockProgress) {
  rt::NelderMead<double, 2> nm;
  const double x0[2] = {-1.2, 1.0}, lo[2] = {-5, -5}, hi[2] = {5, 5};
  ASSERT_TRUE(nm.begin(x0, lo, hi, 0.5, 1e-8));
  double best_at[4] = {};  // best f after 50, 100, 200 evaluations and at the end
  double x[2], f = 0;
  int k = 0;
  for (; nm.ask(x) && k < 5000; ++k) {
    nm.tell(rosenbrock(x));
    nm.best(x, &f);
    if (k + 1 == 50) best_at[0] = f;
    if (k + 1 == 100) best_at[1] = f;
    if (k + 1 == 200) best_at[2] = f;
  }
  ASSERT_TRUE(nm.converged());
  ASSERT_TRUE(nm.best(x, &best_at[3]));
  EXPECT_LT(best_at[0], 24.2);
  EXPECT_LE(best_at[1], best_at[0]);
  EXPECT_LE(best_at[2], best_at[1]);
  EXPECT_LT(best_at[3], 1e-10);
  EXPECT_NEAR(x[0], 1.0, 1e-4);
  EXPECT_NEAR(x[1], 1.0, 2e-4);
}

// The minimiser (1, -2, 0.5) lies outside the box: every point asked is inside, and the search
// ends on the box's nearest face.
TEST(RuntimeNelderMead, BoundsRespected) {
  rt::NelderMead<double, 3> nm;
  const double x0[3] = {0, 0, 0}, lo[3] = {-1, -1, -1}, hi[3] = {0.25, 1, 1};
  ASSERT_TRUE(nm.begin(x0, lo, hi, 0.5, 1e-8));
  double x[3];
  int k = 0;
  for (; nm.ask(x) && k < 5000; ++k) {
    for (int i = 0; i < 3; ++i) {
      EXPECT_GE(x[i], lo[i]) << k;
      EXPECT_LE(x[i], hi[i]) << k;
    }
    nm.tell(bowl(x));
  }
  EXPECT_FALSE(nm.running());
  double f;
  ASSERT_TRUE(nm.best(x, &f));
  // The box optimum: x0 = 0.25, x1 = -1 (bound), x2 = 0.5 (interior).
  EXPECT_NEAR(x[0], 0.25, 1e-6);
  EXPECT_NEAR(x[1], -1.0, 1e-6);
  EXPECT_NEAR(x[2], 0.5, 1e-4);
}

TEST(RuntimeNelderMead, ConvergenceFlagAndAfterwards) {
  rt::NelderMead<double, 3> nm;
  double x[3];
  EXPECT_FALSE(nm.ask(x));  // idle
  const double x0[3] = {0, 0, 0}, lo[3] = {-10, -10, -10}, hi[3] = {10, 10, 10};
  ASSERT_TRUE(nm.begin(x0, lo, hi, 0.5, 0.01));
  ASSERT_TRUE(nm.ask(x));
  EXPECT_EQ(x[0], 0.0);  // the first point is x0
  EXPECT_FALSE(nm.converged());
  const int evals = run(nm, bowl);
  EXPECT_TRUE(nm.converged());
  EXPECT_GT(evals, 4);
  EXPECT_LT(nm.size(), 0.01);
  EXPECT_FALSE(nm.ask(x));
  const int before = nm.evaluations();
  nm.tell(-1.0);  // ignored once converged
  EXPECT_EQ(nm.evaluations(), before);
  double b[3], f;
  ASSERT_TRUE(nm.best(b, &f));
  EXPECT_GE(f, 0.0);
  // A coarser xtol stops sooner.
  rt::NelderMead<double, 3> coarse;
  ASSERT_TRUE(coarse.begin(x0, lo, hi, 0.5, 0.1));
  EXPECT_LT(run(coarse, bowl), evals);
}

// A dimension with lo == hi stays at x0 (NLopt eliminates it): a 2-D search.
TEST(RuntimeNelderMead, FixedDimensionIsEliminated) {
  rt::NelderMead<double, 3> nm;
  const double x0[3] = {0, 0.7, 0}, lo[3] = {-10, 0.7, -10}, hi[3] = {10, 0.7, 10};
  ASSERT_TRUE(nm.begin(x0, lo, hi, 0.5, 1e-8));
  EXPECT_EQ(nm.dimensions(), 2);
  double x[3];
  for (int k = 0; k < 5000 && nm.ask(x); ++k) {
    EXPECT_EQ(x[1], 0.7);
    nm.tell(bowl(x));
  }
  ASSERT_TRUE(nm.converged());
  double f;
  nm.best(x, &f);
  // d/dx0: 6 (x0 - 1) + 0.5 (x1 + 2) = 0 at x1 = 0.7.
  EXPECT_NEAR(x[0], 1.0 - 0.5 * 2.7 / 6.0, 1e-5);
  EXPECT_NEAR(x[2], 0.5, 1e-5);
  // Every dimension fixed: x0 is the only point.
  rt::NelderMead<double, 3> none;
  ASSERT_TRUE(none.begin(x0, x0, x0, 0.5, 0.01));
  ASSERT_TRUE(none.ask(x));
  none.tell(1.0);
  EXPECT_TRUE(none.converged());
}

TEST(RuntimeNelderMead, BadArgumentsLeaveItIdle) {
  rt::NelderMead<double, 2> nm;
  const double x0[2] = {0, 0}, lo[2] = {-1, -1}, hi[2] = {1, 1};
  const double out[2] = {2, 0}, nan[2] = {NAN, 0}, inverted[2] = {1, -1};
  using State = rt::NelderMead<double, 2>::State;
  EXPECT_FALSE(nm.begin(x0, lo, hi, 0.0, 0.01));
  EXPECT_FALSE(nm.begin(x0, lo, hi, 0.5, 0.0));
  EXPECT_FALSE(nm.begin(x0, lo, hi, NAN, 0.01));
  EXPECT_FALSE(nm.begin(out, lo, hi, 0.5, 0.01));
  EXPECT_FALSE(nm.begin(nan, lo, hi, 0.5, 0.01));
  EXPECT_FALSE(nm.begin(x0, lo, inverted, 0.5, 0.01));
  EXPECT_EQ(nm.state(), State::idle);
  double x[2];
  EXPECT_FALSE(nm.ask(x));
  // NaN costs count as +inf: the search goes on and never keeps them.
  ASSERT_TRUE(nm.begin(x0, lo, hi, 0.5, 1e-6));
  int k = 0;
  for (; nm.ask(x) && k < 2000; ++k) nm.tell(x[0] > 0.6 ? NAN : (x[0] - 0.5) * (x[0] - 0.5) + x[1] * x[1]);
  EXPECT_TRUE(nm.converged());
  double f;
  nm.best(x, &f);
  EXPECT_NEAR(x[0], 0.5, 1e-4);
}

TEST(RuntimeNelderMead, NeverAllocates) {
  rt::NelderMead<double, 3> nm;
  const double x0[3] = {0, 0, 0}, lo[3] = {-10, -10, -10}, hi[3] = {10, 10, 10};
  uslc::test::AllocationCounter counter;
  nm.begin(x0, lo, hi, 0.5, 1e-8);
  run(nm, bowl);
  EXPECT_EQ(counter.count(), 0u);
}

// Point for point what NLopt's Nelder–Mead asks (the offline tuner's refiner, through
// AskTellOptimiser), told the same costs: the quadratic bowl, Rosenbrock with a fixed third
// coordinate, and random quadratics inside tight bounds (points pinned to them). Differences
// within 1e-12 (the same operations in the same order: usually bit-equal).
template <class F>
void expect_same_points_as_nlopt(const std::array<double, 3>& x0, const std::array<double, 3>& lo,
                                 const std::array<double, 3>& hi, double step, double xtol, F f) {
  uslc::AskTellOptimiser ref(uslc::AskTellOptimiser::Algorithm::nelder_mead, x0, lo, hi, step, xtol);
  rt::NelderMead<double, 3> nm;
  ASSERT_TRUE(nm.begin(x0.data(), lo.data(), hi.data(), step, xtol));
  std::array<double, 3> a{}, b{};
  int k = 0;
  for (; k < 3000; ++k) {
    const bool more_ref = ref.ask(a);
    const bool more = nm.ask(b.data());
    ASSERT_EQ(more, more_ref) << "evaluation " << k;
    if (!more) break;
    for (int i = 0; i < 3; ++i) ASSERT_NEAR(b[i], a[i], 1e-12) << "evaluation " << k << " x" << i;
    const double v = f(a.data());
    ref.tell(v);
    nm.tell(v);
  }
  EXPECT_LT(k, 3000);
  EXPECT_GE(k, 4);  // at least the initial simplex
}

TEST(RuntimeNelderMead, SamePointsAsNlopt) {
  expect_same_points_as_nlopt({0, 0, 0}, {-10, -10, -10}, {10, 10, 10}, 0.5, 1e-6, bowl);
  expect_same_points_as_nlopt({-1.2, 1.0, 3.0}, {-5, -5, 3.0}, {5, 5, 3.0}, 0.5, 1e-6, rosenbrock);
  std::mt19937_64 rng(11);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  for (int trial = 0; trial < 20; ++trial) {
    double a[3], w[3];
    for (int i = 0; i < 3; ++i) a[i] = 2.0 * u(rng), w[i] = 1.5 + u(rng);
    const auto f = [&](const double* x) {
      double s = 0;
      for (int i = 0; i < 3; ++i) s += w[i] * (x[i] - a[i]) * (x[i] - a[i]);
      return s + 0.3 * (x[0] - a[0]) * (x[2] - a[2]);
    };
    // The tuner's situation: a box around x0, step 0.5..4, xtol 0.01.
    const double step = 0.5 * std::pow(2.0, trial % 4);
    expect_same_points_as_nlopt({0, 0, 0}, {-1, -0.5, -2}, {0.7, 1, 2}, step, 0.01, f);
  }
}

}  // namespace
