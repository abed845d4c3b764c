#include "uslc/tuning/ask_tell.hpp"

#include <nlopt.h>

#include <cmath>

namespace uslc {

AskTellOptimiser::AskTellOptimiser(Algorithm algorithm, const std::array<double, 3>& x0,
                                   const std::array<double, 3>& lo,
                                   const std::array<double, 3>& hi, double step, double xtol)
    : worker_(&AskTellOptimiser::run, this, algorithm, x0, lo, hi, step, xtol) {}

AskTellOptimiser::~AskTellOptimiser() {
  {
    std::lock_guard lock(mutex_);
    if (state_ != State::done) state_ = State::stopping;
  }
  changed_.notify_all();
  worker_.join();
}

bool AskTellOptimiser::ask(std::array<double, 3>& x) {
  std::unique_lock lock(mutex_);
  changed_.wait(lock, [this] { return state_ == State::asking || state_ == State::done; });
  if (state_ == State::done) return false;
  x = point_;
  return true;
}

void AskTellOptimiser::tell(double cost) {
  {
    std::lock_guard lock(mutex_);
    if (state_ != State::asking) return;
    cost_ = cost;
    state_ = State::told;
  }
  changed_.notify_all();
}

double AskTellOptimiser::objective(unsigned n, const double* x, double*, void* data) {
  auto* self = static_cast<AskTellOptimiser*>(data);
  std::unique_lock lock(self->mutex_);
  if (self->state_ != State::stopping) {
    for (unsigned i = 0; i < n; ++i) self->point_[i] = x[i];
    self->state_ = State::asking;
  }
  self->changed_.notify_all();
  self->changed_.wait(lock, [self] { return self->state_ == State::told || self->state_ == State::stopping; });
  if (self->state_ == State::stopping) {
    nlopt_force_stop(static_cast<nlopt_opt>(self->optimiser_));
    return HUGE_VAL;
  }
  self->state_ = State::computing;
  // BOBYQA needs finite values: a diverged experiment's penalty is finite already.
  return std::isfinite(self->cost_) ? self->cost_ : 1e12;
}

void AskTellOptimiser::run(Algorithm algorithm, std::array<double, 3> x0, std::array<double, 3> lo, std::array<double, 3> hi,
                        double step, double xtol) {
  nlopt_opt opt = nlopt_create(
      algorithm == Algorithm::bobyqa ? NLOPT_LN_BOBYQA : NLOPT_LN_NELDERMEAD, 3);
  optimiser_ = opt;
  if (opt != nullptr) {
    nlopt_set_lower_bounds(opt, lo.data());
    nlopt_set_upper_bounds(opt, hi.data());
    nlopt_set_initial_step1(opt, step);
    nlopt_set_xtol_abs1(opt, xtol);
    nlopt_set_min_objective(opt, &AskTellOptimiser::objective, this);
    // Besides convergence the tuner decides when to stop: the destructor forces it.
    double best = 0.0;
    nlopt_optimize(opt, x0.data(), &best);
    nlopt_destroy(opt);
  }
  std::lock_guard lock(mutex_);
  state_ = State::done;
  changed_.notify_all();
}

}  // namespace uslc
