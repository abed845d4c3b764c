// The Gauss–Newton trust region on residual vectors (tuning/least_squares_refiner.hpp): exact on
// linear residuals, convergent on a curved zero-residual problem, inside its box, never asking
// a point it has run, and its error paths.

#include <gtest/gtest.h>

#include <array>
#include <cmath>
#include <algorithm>
#include <functional>
#include <random>
#include <stdexcept>
#include <vector>

#include "uslc/tuning/least_squares_refiner.hpp"

namespace {

using uslc::LeastSquaresRefiner;
using Point = LeastSquaresRefiner::Point;
using Residual = LeastSquaresRefiner::Residual;
using Sample = LeastSquaresRefiner::Sample;
using Function = std::function<Residual(const Point&)>;

double norm(const Residual& r) { return std::sqrt(r[0] * r[0] + r[1] * r[1] + r[2] * r[2] + r[3] * r[3]); }

struct Trace {
  std::vector<Sample> samples;
  Sample best;
  int asks = 0;
  bool converged = false;
};

//! Drives the refiner as the tuner does: ask, evaluate, keep the best, tell; at most `budget`
//! evaluations. `smooth` marks which points join the model.
Trace drive(LeastSquaresRefiner& refiner, const Function& f, const Point& x0, int budget,
          const std::function<bool(const Point&)>& smooth = {}) {
  Trace run;
  run.best = {x0, f(x0), true};
  run.samples.push_back(run.best);
  for (; run.asks < budget; ++run.asks) {
    Point x{};
    if (!refiner.ask(run.best, run.samples, x)) {
      run.converged = true;
      break;
    }
    const Sample s{x, f(x), smooth ? smooth(x) : true};
    const bool improved = norm(s.r) < norm(run.best.r);
    run.samples.push_back(s);
    if (improved) run.best = s;
    refiner.tell(s, improved);
  }
  return run;
}

const Point kLo{-10, -10, -10}, kHi{10, 10, 10};

TEST(LeastSquaresRefiner, SolvesLinearResidualsExactly) {
  // r = A x + b with A of rank 3: the minimum is the least-squares solution. With three
  // geometry steps the fitted model is exact, so a few model steps reach it.
  std::mt19937_64 rng(5);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  int solved = 0;
  for (int trial = 0; trial < 20; ++trial) {
    std::array<std::array<double, 3>, 4> a{};
    Residual b{};
    for (auto& row : a)
      for (double& v : row) v = u(rng);
    for (double& v : b) v = u(rng);
    const Function f = [&](const Point& x) {
      Residual r{};
      for (std::size_t i = 0; i < 4; ++i) r[i] = a[i][0] * x[0] + a[i][1] * x[1] + a[i][2] * x[2] + b[i];
      return r;
    };
    // The least-squares minimum, from the normal equations (Cramer's rule on A^T A).
    double m[3][3] = {}, g[3] = {};
    for (int i = 0; i < 3; ++i) {
      for (int j = 0; j < 3; ++j)
        for (int k = 0; k < 4; ++k) m[i][j] += a[k][i] * a[k][j];
      for (int k = 0; k < 4; ++k) g[i] -= a[k][i] * b[k];
    }
    const auto det = [](double q[3][3]) {
      return q[0][0] * (q[1][1] * q[2][2] - q[1][2] * q[2][1]) -
             q[0][1] * (q[1][0] * q[2][2] - q[1][2] * q[2][0]) +
             q[0][2] * (q[1][0] * q[2][1] - q[1][1] * q[2][0]);
    };
    Point x_star{};
    for (int c = 0; c < 3; ++c) {
      double q[3][3];
      for (int i = 0; i < 3; ++i)
        for (int j = 0; j < 3; ++j) q[i][j] = j == c ? g[i] : m[i][j];
      x_star[static_cast<std::size_t>(c)] = det(q) / det(m);
    }
    const double j_star = norm(f(x_star));
    if (std::abs(x_star[0]) > 5 || std::abs(x_star[1]) > 5 || std::abs(x_star[2]) > 5) continue;  // off the box
    ++solved;

    LeastSquaresRefiner refiner(kLo, kHi, 0.5, 1e-6);
    const Trace run = drive(refiner, f, {0, 0, 0}, 60);
    EXPECT_NEAR(norm(run.best.r), j_star, 1e-6 * (1.0 + j_star)) << "trial " << trial;
  }
  EXPECT_GE(solved, 15);
}

TEST(LeastSquaresRefiner, ConvergesOnACurvedZeroResidualProblem) {
  // Rosenbrock's valley as residuals, plus a linear third coordinate: root (1, 1, 0.5).
  const Function f = [](const Point& x) {
    return Residual{10.0 * (x[1] - x[0] * x[0]), 1.0 - x[0], x[2] - 0.5, 0.0};
  };
  LeastSquaresRefiner refiner(kLo, kHi, 0.5, 1e-8);
  const Trace run = drive(refiner, f, {-1.2, 1.0, 0.0}, 200);
  EXPECT_LT(norm(run.best.r), 1e-6);
  EXPECT_NEAR(run.best.x[0], 1.0, 1e-5);
  EXPECT_NEAR(run.best.x[1], 1.0, 1e-5);
  EXPECT_NEAR(run.best.x[2], 0.5, 1e-5);
}

TEST(LeastSquaresRefiner, StaysInItsBoxKeepsFixedCoordinatesAndNeverRepeatsAPoint) {
  // The unconstrained minimum (3, -2) lies outside the box: the best ends on its edge. The
  // third coordinate is fixed (lo == hi).
  const Point lo{-1, -1, 0.25}, hi{1, 1, 0.25};
  const Function f = [](const Point& x) { return Residual{x[0] - 3.0, x[1] + 2.0, 0.1 * x[0] * x[1], 0.0}; };
  LeastSquaresRefiner refiner(lo, hi, 0.4, 1e-4);
  const Trace run = drive(refiner, f, {0, 0, 0.25}, 100);
  EXPECT_TRUE(run.converged);
  for (std::size_t k = 1; k < run.samples.size(); ++k) {
    const Point& x = run.samples[k].x;
    for (std::size_t i = 0; i < 3; ++i) {
      EXPECT_GE(x[i], lo[i]);
      EXPECT_LE(x[i], hi[i]);
    }
    EXPECT_EQ(x[2], 0.25);
    for (std::size_t q = 0; q < k; ++q)
      EXPECT_FALSE(run.samples[q].x == x) << "point " << k << " repeats point " << q;
  }
  EXPECT_NEAR(run.best.x[0], 1.0, 1e-3);
  EXPECT_NEAR(run.best.x[1], -1.0, 1e-3);
}

TEST(LeastSquaresRefiner, StopsAtACliffItCannotSee) {
  // Past x0 > 0.6 the residuals jump (a time not reached); those points are not smooth and the
  // model never sees them. The smooth part's minimum (1, 0, 0) lies past the cliff: the best
  // must end on the cliff's edge, never past it, and near the constrained minimum (0.6, 0, 0),
  // J = 0.4. The model does not know the cliff's normal (it guesses it from the failed points'
  // directions), so it may stop short along the edge: 20 % is the stated allowance.
  const auto past = [](const Point& x) { return x[0] > 0.6; };
  const Function f = [&](const Point& x) {
    return past(x) ? Residual{5.0, 5.0, 5.0, 5.0} : Residual{x[0] - 1.0, x[1], x[2], 0.0};
  };
  LeastSquaresRefiner refiner(kLo, kHi, 0.5, 1e-4);
  const Trace run = drive(refiner, f, {0, 0.3, -0.2}, 200, [&](const Point& x) { return !past(x); });
  EXPECT_TRUE(run.converged);
  EXPECT_FALSE(past(run.best.x));
  EXPECT_NEAR(run.best.x[0], 0.6, 1e-3);
  EXPECT_LT(norm(run.best.r), 1.2 * 0.4);
}

TEST(LeastSquaresRefiner, StretchesAlongAFlatDirectionWithinTheStepLimit) {
  // The residuals feel x1 a hundred times less than x0, and x1's minimum lies 4 units away. The
  // trust region (radius at most twice the first, 2 x 0.5) stretches along x1, so a step moves x1
  // by more than a round region allows; and no step moves a coordinate by more than the step
  // limit from the best it started from.
  const Function f = [](const Point& x) { return Residual{x[0] - 0.2, 0.01 * (x[1] - 4.0), x[2], 0.0}; };
  for (const double max_step : {0.7, 3.0}) {
    LeastSquaresRefiner refiner(kLo, kHi, 0.5, 1e-6, max_step);
    Trace run;
    run.best = {{0, 0, 0}, f({0, 0, 0}), true};
    run.samples.push_back(run.best);
    double longest = 0.0;  // the longest move of x1 in one step
    for (; run.asks < 40; ++run.asks) {
      Point x{};
      if (!refiner.ask(run.best, run.samples, x)) break;
      for (std::size_t i = 0; i < 3; ++i) EXPECT_LE(std::abs(x[i] - run.best.x[i]), max_step + 1e-12);
      longest = std::max(longest, std::abs(x[1] - run.best.x[1]));
      const Sample s{x, f(x), true};
      const bool improved = norm(s.r) < norm(run.best.r);
      run.samples.push_back(s);
      if (improved) run.best = s;
      refiner.tell(s, improved);
    }
    EXPECT_LT(norm(run.best.r), 1e-6) << "max step " << max_step;
    EXPECT_NEAR(run.best.x[1], 4.0, 1e-4) << "max step " << max_step;
    if (max_step > 1.0) EXPECT_GT(longest, 1.0);
  }
}

TEST(LeastSquaresRefiner, RefusesBadRadiiAndBoxes) {
  EXPECT_THROW(LeastSquaresRefiner(kLo, kHi, 0.5, 0.0), std::invalid_argument);
  EXPECT_THROW(LeastSquaresRefiner(kLo, kHi, 0.1, 0.2), std::invalid_argument);
  EXPECT_THROW(LeastSquaresRefiner(kLo, kHi, NAN, 0.1), std::invalid_argument);
  EXPECT_THROW(LeastSquaresRefiner({1, 0, 0}, {0, 1, 1}, 0.5, 0.1), std::invalid_argument);
  EXPECT_THROW(LeastSquaresRefiner(kLo, kHi, 0.5, 0.1, 0.0), std::invalid_argument);
  // Every coordinate fixed: nothing to ask.
  LeastSquaresRefiner fixed({1, 2, 3}, {1, 2, 3}, 0.5, 0.1);
  Point x{};
  EXPECT_FALSE(fixed.ask({{1, 2, 3}, {1, 0, 0, 0}, true}, {}, x));
}

}  // namespace
