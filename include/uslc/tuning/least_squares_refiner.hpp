#pragma once
//! A derivative-free Gauss–Newton trust region on the cost's residual vector, in the manner of
//! DFO-LS and POUNDERS: J = |r| with r the four weighted indicator deviations
//! (paper_cost_residuals), so every experiment tells how each indicator moved, not only J. A
//! linear model r(x) ≈ r(c) + M (x − c) over ln K is fitted to the experiments near the best c
//! (every experiment of the run counts, the policy's too); the next point minimises |r(c) + M δ|
//! within the trust radius. Where the experiments do not span a direction, the next point
//! explores it instead (a geometry step). No Debian library does derivative-free least squares
//! one evaluation at a time (NLopt minimises a scalar only), hence this file.

#include <array>
#include <limits>
#include <vector>

namespace uslc {

class LeastSquaresRefiner {
 public:
  using Point = std::array<double, 3>;     //!< ln K
  using Residual = std::array<double, 4>;  //!< J = |r|
  struct Sample {
    Point x;
    Residual r;
    //! False past a cliff of the indicators (a time not reached) or for a diverged run: the
    //! point is known, its residuals would spoil the linear fit.
    bool smooth = true;
  };

  //! Refines inside [lo, hi] (lo[i] == hi[i] fixes coordinate i) from the trust radius `radius`;
  //! converged once the radius falls below `min_radius`; no coordinate moves by more than
  //! `max_step` from the best in one step (the tuner's per-cycle change limit). Throws
  //! std::invalid_argument for radii that are not 0 < min_radius < radius, a box with lo > hi or
  //! a max step that is not > 0.
  LeastSquaresRefiner(const Point& lo, const Point& hi, double radius, double min_radius,
                      double max_step = std::numeric_limits<double>::infinity());

  //! The next point to evaluate from the best sample so far, fitting the model to the smooth
  //! `samples` (the run's experiments) and never asking a point near one of them again. False
  //! once converged.
  bool ask(const Sample& best, const std::vector<Sample>& samples, Point& next);
  //! The outcome of the last asked point, as run, and whether it became the best (a candidate
  //! may be refused for robustness although its J is lower).
  void tell(const Sample& evaluated, bool improved);

  double radius() const noexcept { return radius_; }

 private:
  Point lo_, hi_;
  double radius_, max_radius_, min_radius_;  // the radius grows to at most twice the first
  double max_step_;
  Point stretch_{1.0, 1.0, 1.0};  //!< the trust region's semi-axes, in radii
  // The last asked step, for the trust-region update: a model step (with the reduction of |r|²
  // its model predicted and whether it reached the radius) or a geometry step.
  bool model_step_ = false, at_radius_ = false;
  double predicted_ = 0.0, best_norm2_ = 0.0;
};

}  // namespace uslc
