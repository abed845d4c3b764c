#include "uslc/baselines/black_box.hpp"

#include <nlopt.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <exception>
#include <limits>
#include <random>
#include <stdexcept>
#include <string>

#include "recorder.hpp"
#include "uslc/search/log_box.hpp"

namespace uslc {
namespace {

struct Search {
  detail::Recorder* recorder = nullptr;
  const BlackBoxOptions* options = nullptr;
  PidGains initial;
  std::array<double, 3> x0{};
  double initial_objective = 0.0;
  bool initial_reused = false;
  Move name = Move::nelder_mead;
  std::exception_ptr error;
  nlopt_opt opt = nullptr;
};

PidGains to_gains(const double* x, const PidGains& initial) {
  return {std::exp(x[0]), std::exp(x[1]), std::exp(x[2]), initial.n};
}

double objective_of(const CycleRecord& c, const BlackBoxOptions& o) {
  const double j = std::isfinite(c.cost) ? c.cost : o.divergence_penalty;
  return c.diverged ? j + o.divergence_penalty : j;
}

double nlopt_objective(unsigned, const double* x, double*, void* data) {
  auto& s = *static_cast<Search*>(data);
  // NLopt starts at x0: that is experiment 0, already run.
  if (!s.initial_reused && x[0] == s.x0[0] && x[1] == s.x0[1] && x[2] == s.x0[2]) {
    s.initial_reused = true;
    return s.initial_objective;
  }
  try {
    const CycleRecord& c = s.recorder->run(to_gains(x, s.initial), s.name);
    const double value = objective_of(c, *s.options);
    if (s.recorder->stop_reason() != StopReason::none) nlopt_force_stop(s.opt);
    return value;
  } catch (...) {
    s.error = std::current_exception();  // never throw through NLopt's C frames
    nlopt_force_stop(s.opt);
    return std::numeric_limits<double>::max();
  }
}

}  // namespace

void BlackBoxOptions::validate() const {
  auto require = [](bool ok, const char* what) {
    if (!ok) throw std::invalid_argument(std::string("black-box tuning: ") + what);
  };
  require(std::isfinite(box_decades) && box_decades > 0.0, "box_decades must be > 0");
  require(std::isfinite(initial_step) && initial_step > 0.0, "initial_step must be > 0");
  require(std::isfinite(divergence_penalty) && divergence_penalty >= 0.0,
          "divergence_penalty must be >= 0");
  require(restarts >= -1, "restarts must be >= -1");
}

TuningResult tune_black_box(Environment& env, BlackBoxMethod method, const PidGains& initial,
                            const TunerSettings& settings, const BlackBoxOptions& options,
                            const CycleCallback& on_cycle) {
  options.validate();
  const double k0[3] = {initial.kp, initial.ki, initial.kd};
  const char* names[3] = {"kp", "ki", "kd"};
  for (int i = 0; i < 3; ++i)
    if (!(std::isfinite(k0[i]) && k0[i] > 0.0))
      throw std::invalid_argument(std::string("black-box tuning searches ln K: initial ") + names[i] +
                                  " must be > 0, got " + std::to_string(k0[i]));
  detail::Recorder rec(env, initial, settings, on_cycle);
  const Move name = method == BlackBoxMethod::nelder_mead ? Move::nelder_mead
                    : method == BlackBoxMethod::bobyqa    ? Move::bobyqa
                                                          : Move::random;

  // The box in ln K: +-box_decades around the initial gains, inside the absolute bounds.
  const GainLimits& l = settings.limits;
  const double lo_abs[3] = {l.min.kp, l.min.ki, l.min.kd}, hi_abs[3] = {l.max.kp, l.max.ki, l.max.kd};
  std::array<double, 3> x0{}, lo{}, hi{};
  const double half = std::log(10.0) * options.box_decades;
  for (int i = 0; i < 3; ++i) {
    x0[i] = std::log(k0[i]);
    const LogInterval<double> box = log_box(x0[i], lo_abs[i], hi_abs[i], half);
    lo[i] = box.lo, hi[i] = box.hi;
    if (!(lo[i] <= x0[i] && x0[i] <= hi[i]))
      throw std::invalid_argument(std::string("black-box tuning: initial ") + names[i] +
                                  " is outside the gain limits");
  }

  const CycleRecord& first = rec.run(initial, name);
  if (rec.stop_reason() != StopReason::none) return rec.finish(StopReason::cycles);

  if (method == BlackBoxMethod::random) {
    std::mt19937_64 rng(options.seed);
    while (rec.stop_reason() == StopReason::none) {
      double x[3];
      for (int i = 0; i < 3; ++i) x[i] = std::uniform_real_distribution<double>(lo[i], hi[i])(rng);
      rec.run(to_gains(x, initial), name);
    }
    return rec.finish(StopReason::cycles);
  }

  // Each run starts from the best so far (its objective known: no experiment) with the
  // initial step; a restart follows one that converged before the budget.
  double start_objective = objective_of(first, options);
  nlopt_result status = NLOPT_SUCCESS;
  for (int run = 0; rec.stop_reason() == StopReason::none && (run == 0 || options.restarts < 0 || run <= options.restarts);
       ++run) {
    Search s;
    s.recorder = &rec;
    s.options = &options;
    s.initial = initial;
    const PidGains& from = rec.result().best_gains;
    s.x0 = {std::log(from.kp), std::log(from.ki), std::log(from.kd)};
    s.initial_objective = start_objective;
    s.name = name;
    s.opt = nlopt_create(method == BlackBoxMethod::bobyqa ? NLOPT_LN_BOBYQA : NLOPT_LN_NELDERMEAD, 3);
    if (!s.opt) throw std::runtime_error("black-box tuning: NLopt could not create the optimiser");
    nlopt_set_lower_bounds(s.opt, lo.data());
    nlopt_set_upper_bounds(s.opt, hi.data());
    double step[3];
    for (int i = 0; i < 3; ++i) step[i] = std::min(options.initial_step, 0.49 * (hi[i] - lo[i]));
    nlopt_set_initial_step(s.opt, step);
    nlopt_set_min_objective(s.opt, nlopt_objective, &s);
    // One evaluation beyond the budget is never run: the recorder stops at max_cycles.
    nlopt_set_maxeval(s.opt, settings.max_cycles - rec.experiments() + 1);
    nlopt_set_xtol_abs1(s.opt, 1e-4);
    double x[3] = {s.x0[0], s.x0[1], s.x0[2]};
    double fmin = 0.0;
    const int before = rec.experiments();
    status = nlopt_optimize(s.opt, x, &fmin);
    nlopt_destroy(s.opt);
    if (s.error) std::rethrow_exception(s.error);
    if (rec.experiments() == before) break;  // nothing new to try from there
    // The best so far is the last accepted experiment.
    const auto& h = rec.result().history;
    start_objective = objective_of(*std::find_if(h.rbegin(), h.rend(), [](const CycleRecord& c) { return c.accepted; }),
                                   options);
  }
  // The optimiser converged before the budget: count it as stalled, as the tuner does.
  return rec.finish(status > 0 ? StopReason::stalled : StopReason::cycles);
}

}  // namespace uslc
