#include "uslc/tuning/least_squares_refiner.hpp"

#include <Eigen/Dense>

#include <algorithm>
#include <cmath>
#include <stdexcept>

namespace uslc {
namespace {

constexpr double kReach = 2.0;            // samples within this many radii of the best fit the model
constexpr double kPoised = 0.3;           // smallest singular value of the scaled displacements
constexpr double kGrowBelow = 0.7;        // reduction ratio to grow a step that reached the radius
constexpr double kShrinkBelow = 0.1;      // ... and below which the radius halves
constexpr double kMaxStretch = 10.0;      // the trust region's longest axis over its shortest

double norm2(const LeastSquaresRefiner::Residual& r) {
  return r[0] * r[0] + r[1] * r[1] + r[2] * r[2] + r[3] * r[3];
}

bool usable(const LeastSquaresRefiner::Sample& s) {
  if (!s.smooth) return false;
  for (double v : s.r)
    if (!std::isfinite(v)) return false;
  for (double v : s.x)
    if (!std::isfinite(v)) return false;
  return true;
}

using Point = LeastSquaresRefiner::Point;
using Sample = LeastSquaresRefiner::Sample;

//! One ask's view of ln K: the free coordinates, and displacements measured in radii, each
//! coordinate stretched by its stretch (the trust region is an ellipse, longer along the gains
//! the residuals are less sensitive to). The radius is the refiner's, as it shrinks.
struct Frame {
  const Sample& best;
  const std::vector<Sample>& samples;
  const Point &lo, &hi, &stretch;
  const double& radius;
  double max_step;
  std::array<std::size_t, 3> free{};
  Eigen::Index nf = 0;

  Frame(const Sample& b, const std::vector<Sample>& all, const Point& l, const Point& h,
        const Point& st, const double& r, double step)
      : best(b), samples(all), lo(l), hi(h), stretch(st), radius(r), max_step(step) {
    for (std::size_t i = 0; i < 3; ++i)
      if (hi[i] > lo[i]) free[static_cast<std::size_t>(nf++)] = i;
  }
  std::size_t coordinate(Eigen::Index j) const { return free[static_cast<std::size_t>(j)]; }

  Eigen::VectorXd scaled(const Point& p, const Point& from) const {
    Eigen::VectorXd d(nf);
    for (Eigen::Index j = 0; j < nf; ++j) {
      const std::size_t i = coordinate(j);
      d(j) = (p[i] - from[i]) / (radius * stretch[i]);
    }
    return d;
  }
  //! The point a scaled step from the best leads to, inside the box and the step limit.
  Point point_at(const Eigen::VectorXd& step) const {
    Point p = best.x;
    for (Eigen::Index j = 0; j < nf; ++j) {
      const std::size_t i = coordinate(j);
      const double move = std::clamp(radius * stretch[i] * step(j), -max_step, max_step);
      p[i] = std::clamp(best.x[i] + move, lo[i], hi[i]);
    }
    return p;
  }
  double length(const Point& p) const { return scaled(p, best.x).norm(); }
  //! A point (nearly) run before: its outcome is known.
  bool asked_before(const Point& p) const {
    for (const Sample& q : samples)
      if (scaled(p, q.x).norm() < 0.1) return true;
    return false;
  }
};

//! What the model is fitted to: the usable samples within reach, as scaled displacements from
//! the best (m x nf) and residual changes (m x 4); and the displacements to the points past a
//! cliff within reach.
struct Neighbourhood {
  Eigen::MatrixXd d, dr;
  std::vector<Eigen::VectorXd> cliffs;
};

Neighbourhood neighbourhood(const Frame& f) {
  std::vector<const Sample*> near;
  for (const Sample& s : f.samples) {
    const double d = f.length(s.x);
    if (usable(s) && d > 1e-12 && d <= kReach) near.push_back(&s);
  }
  const auto m = static_cast<Eigen::Index>(near.size());
  Neighbourhood out;
  for (const Sample& q : f.samples) {
    if (q.smooth || !(f.length(q.x) <= kReach)) continue;
    const Eigen::VectorXd d = f.scaled(q.x, f.best.x);
    if (d.norm() > 1e-12) out.cliffs.push_back(d);
  }
  out.d.resize(m, f.nf);
  out.dr.resize(m, 4);
  for (Eigen::Index k = 0; k < m; ++k) {
    const Sample& s = *near[static_cast<std::size_t>(k)];
    out.d.row(k) = f.scaled(s.x, f.best.x).transpose();
    for (Eigen::Index q = 0; q < 4; ++q)
      out.dr(k, q) = s.r[static_cast<std::size_t>(q)] - f.best.r[static_cast<std::size_t>(q)];
  }
  return out;
}

//! Geometry: the direction the samples span least (with fewer samples than dimensions, one
//! they do not span), away from them, or its opposite. False when both are boxed in.
bool geometry_step(const Frame& f, const Eigen::MatrixXd& d,
                   const Eigen::JacobiSVD<Eigen::MatrixXd>& svd, Point& next) {
  Eigen::VectorXd v = Eigen::VectorXd::Unit(f.nf, 0);
  if (d.rows() > 0) {
    v = svd.matrixV().col(f.nf - 1);
    if ((d * v).sum() > 0.0) v = -v;
  }
  next = f.point_at(v);
  if (f.length(next) < 0.5 || f.asked_before(next)) next = f.point_at(-v);
  return !(f.length(next) < 0.5 || f.asked_before(next));
}

//! The stretch for the next step: each gain by how much less sensitive the residuals are to it
//! than to the most sensitive one (per unit of ln K, from the model a, 4 x nf), at most
//! kMaxStretch: on a long flat valley (a gain with little effect that must still move far) the
//! steps can follow it.
Point next_stretch(const Frame& f, const Eigen::MatrixXd& a) {
  Point sensitivity{};
  double most = 0.0;
  for (Eigen::Index j = 0; j < f.nf; ++j) {
    const std::size_t i = f.coordinate(j);
    sensitivity[i] = a.col(j).norm() / f.stretch[i];
    most = std::max(most, sensitivity[i]);
  }
  Point out = f.stretch;
  if (most > 0.0)
    for (Eigen::Index j = 0; j < f.nf; ++j) {
      const std::size_t i = f.coordinate(j);
      out[i] = std::clamp(most / std::max(sensitivity[i], 1e-300), 1.0, kMaxStretch);
    }
  return out;
}

//! Minimises |r0 + a s| over |s| <= 1 given h = a'a and g = a'r0 (Levenberg–Marquardt: the
//! smallest damping mu that keeps the step inside, by bisection in ln mu).
Eigen::VectorXd damped_step(const Eigen::MatrixXd& h, const Eigen::VectorXd& g, double& mu) {
  const Eigen::Index nf = h.rows();
  const auto solve = [&](double damping) -> Eigen::VectorXd {
    const Eigen::MatrixXd hm = h + damping * Eigen::MatrixXd::Identity(nf, nf);
    return -hm.ldlt().solve(g);
  };
  const double tiny = 1e-12 * (h.trace() + 1e-300);
  mu = tiny;
  Eigen::VectorXd s = solve(mu);
  if (!(s.allFinite() && s.norm() <= 1.0)) {
    double lo = std::log(tiny), hi = std::log(std::max(g.norm(), 2.0 * tiny));
    for (int it = 0; it < 60; ++it) {
      const double mid = 0.5 * (lo + hi);
      const Eigen::VectorXd sm = solve(std::exp(mid));
      (sm.allFinite() && sm.norm() <= 1.0 ? hi : lo) = mid;
    }
    mu = std::exp(hi);
    s = solve(mu);
  }
  return s;
}

//! Keeps the step on the best's side of the bisector between it and every point past a cliff
//! within reach: the cliff lies somewhere between them, and the model knows nothing of it. Each
//! violated half-space is met by the model's own minimiser on its boundary (the projection in
//! the metric of the damped model), a few rounds.
void keep_off_cliffs(Eigen::VectorXd& s, const Eigen::MatrixXd& metric,
                     const std::vector<Eigen::VectorXd>& cliffs) {
  const auto metric_ldlt = metric.ldlt();
  for (int round = 0; round < 8; ++round) {
    bool violated = false;
    for (const auto& cliff : cliffs) {
      const double excess = s.dot(cliff) - 0.5 * cliff.squaredNorm();
      if (!(excess > 1e-12)) continue;
      const Eigen::VectorXd w = metric_ldlt.solve(cliff);
      s -= (excess / cliff.dot(w)) * w;
      violated = true;
    }
    if (!violated) break;
  }
}

}  // namespace

LeastSquaresRefiner::LeastSquaresRefiner(const Point& lo, const Point& hi, double radius,
                                         double min_radius, double max_step)
    : lo_(lo), hi_(hi), radius_(radius), max_radius_(2.0 * radius), min_radius_(min_radius),
      max_step_(max_step) {
  if (!(max_step > 0.0)) throw std::invalid_argument("least-squares refiner: max step must be > 0");
  if (!(min_radius > 0.0 && radius > min_radius && std::isfinite(radius)))
    throw std::invalid_argument("least-squares refiner: radii must satisfy 0 < min < initial");
  for (std::size_t i = 0; i < 3; ++i)
    if (!(lo[i] <= hi[i])) throw std::invalid_argument("least-squares refiner: box with lo > hi");
}

bool LeastSquaresRefiner::ask(const Sample& best, const std::vector<Sample>& samples, Point& next) {
  const Frame f(best, samples, lo_, hi_, stretch_, radius_, max_step_);
  if (f.nf == 0) return false;
  while (radius_ >= min_radius_) {
    const Neighbourhood near = neighbourhood(f);
    const Eigen::Index m = near.d.rows();
    Eigen::JacobiSVD<Eigen::MatrixXd> svd;
    if (m > 0) svd.compute(near.d, Eigen::ComputeThinU | Eigen::ComputeFullV);
    if (m < f.nf || svd.singularValues()(f.nf - 1) < kPoised) {
      if (!geometry_step(f, near.d, svd, next)) {  // boxed in: a smaller radius
        radius_ *= 0.5;
        continue;
      }
      model_step_ = false;
      return true;
    }

    // The model r ≈ r0 + a s over the scaled step s; minimise |r0 + a s| over |s| <= 1, off
    // the cliffs, then back within the radius.
    const Eigen::MatrixXd a = svd.solve(near.dr).transpose();  // 4 x nf
    const Point stretch_next = next_stretch(f, a);
    Eigen::Vector4d r0;
    for (Eigen::Index q = 0; q < 4; ++q) r0(q) = best.r[static_cast<std::size_t>(q)];
    const Eigen::MatrixXd h = a.transpose() * a;
    double mu = 0.0;
    Eigen::VectorXd s = damped_step(h, a.transpose() * r0, mu);
    keep_off_cliffs(s, h + mu * Eigen::MatrixXd::Identity(f.nf, f.nf), near.cliffs);
    if (s.norm() > 1.0) s /= s.norm();
    next = f.point_at(s);
    const Eigen::VectorXd taken = f.scaled(next, best.x);
    predicted_ = r0.squaredNorm() - (r0 + a * taken).squaredNorm();
    at_radius_ = taken.norm() >= 0.9;  // after the cliffs and the box: may the radius grow?
    if (!(taken.norm() >= 0.05 && predicted_ > 1e-12 * r0.squaredNorm()) || f.asked_before(next)) {
      radius_ *= 0.5;  // the model sees no progress within the radius
      continue;
    }
    best_norm2_ = norm2(best.r);
    model_step_ = true;
    stretch_ = stretch_next;
    return true;
  }
  return false;
}

void LeastSquaresRefiner::tell(const Sample& evaluated, bool improved) {
  if (!model_step_) {
    // A geometry point past a cliff adds nothing to the model: look closer.
    if (!evaluated.smooth && !improved) radius_ *= 0.5;
    return;
  }
  // Past a cliff: the next step is cut at the bisector instead (ask), no need to shrink.
  if (!evaluated.smooth && !improved) {
    model_step_ = false;
    return;
  }
  const double ratio = improved ? (best_norm2_ - norm2(evaluated.r)) / predicted_ : -1.0;
  if (ratio >= kGrowBelow && at_radius_) radius_ = std::min(2.0 * radius_, max_radius_);
  else if (ratio < kShrinkBelow) radius_ *= 0.5;
  model_step_ = false;
}

}  // namespace uslc
