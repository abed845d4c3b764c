#include "uslc/tuning/model_proposal.hpp"

#include <nlopt.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <utility>
#include <vector>

#include "uslc/metrics/evaluation.hpp"
#include "uslc/metrics/integral_criteria.hpp"
#include "uslc/metrics/paper_indicators.hpp"
#include "uslc/metrics/step_info.hpp"
#include "uslc/plant/plant.hpp"
#include "uslc/analysis/loop_margins.hpp"
#include "uslc/analysis/loop_sensitivity.hpp"
#include "uslc/search/log_box.hpp"
#include "uslc/tuning/evaluator.hpp"  // ranked as the evaluator ranks: too sensitive behind every robust point

namespace uslc {
namespace {

constexpr double kUnusable = 1e6;      // diverged or no finite J: behind everything
constexpr int kGridAxis = 9, kIaeStarts = 3, kCostStarts = 12, kLocalEvaluations = 300;
constexpr int kMsPointsPerDecade = 100;  // a delayed loop's ripples need more than the expert's 40
constexpr double kMaxBias = 0.2;         // of a residual: 20 % of a target time, 26 % of overshoot

//! What a local search minimises: J, or the smooth IAE / (|r| T0) whose robust minimiser lies
//! in J's good basin far more often than the grid's lowest J does (the expert's K_ref, stage 1).
enum class Objective { cost, iae };

struct Search {
  const TransferFunction* model = nullptr;
  Plant plant;
  PidSettings controller;
  ExperimentSettings experiment;
  const TunerSettings* settings = nullptr;
  PidGains centre;
  double ms_limit = 0.0, time_scale = 1.0;
  Objective objective = Objective::cost;
  std::array<bool, 3> free{};
  StepResponse buffer;
  int simulations = 0;
  ModelProposal best;  // the lowest J of a robust point so far
  double best_cost = std::numeric_limits<double>::infinity();
  double last_iae = kUnusable;  // the last value()'s IAE ranking
  std::array<double, 4> bias{};  // added to the model's residuals (the modifier)
  bool last_smooth = false;      // the last value()'s response reached both times
  std::array<double, 4> last_residuals{};

  Search(const TransferFunction& m, const PidSettings& c, const ExperimentSettings& e,
         const TunerSettings& s, const PidGains& k, double limit, double t)
      : model(&m), plant(m), controller(c), experiment(e), settings(&s), centre(k),
        ms_limit(limit), time_scale(t) {}

  PidGains gains_at(const double* x) const {
    PidGains g = centre;
    double* k[3] = {&g.kp, &g.ki, &g.kd};
    for (std::size_t i = 0; i < 3; ++i)
      if (free[i]) *k[i] = std::exp(x[i]);
    return g;
  }

  //! The evaluator's ranking of gains on the model by J (and by IAE into last_iae); keeps the
  //! robust point of lowest J. Ms only where it can matter (two fifths of a simulation's cost):
  //! ranking by IAE, or a J that would become the best; a J above the best is returned as it
  //! is, robust or not, which ranks it behind the best just the same.
  double value(const PidGains& g) {
    ++simulations;
    last_iae = kUnusable;
    last_smooth = false;
    controller.gains = g;
    run_step_experiment(plant, controller, experiment, buffer);
    if (buffer.diverged) return kUnusable;
    const StepResponse& r = buffer;
    StepEvaluation e;  // what J reads, no more
    e.paper = paper_indicators(r.t, r.y, r.t0, r.amplitude);
    const bool standard = settings->indicators == IndicatorSet::standard || std::isfinite(settings->overshoot_limit);
    if (standard) e.standard = standard_step_info(r.t, r.y, r.t0);
    last_smooth = e.paper.rise_time && e.paper.settling_time;
    last_residuals = tuning_residuals(e, *settings, r.duration - r.t0, r.amplitude);
    double sum = 0.0;
    for (std::size_t i = 0; i < 4; ++i) sum += (last_residuals[i] + bias[i]) * (last_residuals[i] + bias[i]);
    const double j = std::sqrt(sum);
    if (!std::isfinite(j)) return kUnusable;
    if (objective == Objective::cost && !(j < best_cost)) return j;
    double ms = std::numeric_limits<double>::quiet_NaN();
    // A loop the window shows ringing or creeping away is no proposal: unstable on the model.
    if (!closed_loop_stable(*model, g)) return last_iae = kUnusable;
    const double over = Evaluator::overshoot_excess(e.standard.overshoot, settings->overshoot_limit);
    if (ms_limit > 0.0) {
      ms = max_sensitivity(*model, g, time_scale, kMsPointsPerDecade);
      const double excess = std::min(ms - ms_limit, 1e6);
      if (excess > 0.0 || over > 0.0) return last_iae = Evaluator::merit(j, std::max(excess, 0.0) + over);
    } else if (over > 0.0) {
      return last_iae = Evaluator::merit(j, over);
    }
    // The experiment's own samples: the checks of integral_criteria hold.
    const double iae = integral_criteria_unchecked(r.t, r.e, {}, r.t0).iae /
                       (std::abs(r.amplitude) * time_scale);
    if (std::isfinite(iae)) last_iae = std::min(iae, 0.5 * kTooSensitive);
    if (j < best_cost) best_cost = j, best = {g, j, ms, 0};
    return j;
  }
};

double nlopt_value(unsigned, const double* x, double*, void* data) {
  auto& s = *static_cast<Search*>(data);
  const double j = s.value(s.gains_at(x));
  return s.objective == Objective::cost ? j : s.last_iae;
}

}  // namespace

ExperimentSettings model_experiment(const ExperimentSettings& experiment,
                                    const TransferFunction& model) {
  ExperimentSettings e = experiment;
  e.noise_std = 0.0;
  if (model.delay > 0.0) e.mode = ControllerMode::discrete;
  return e;
}

std::optional<ModelProposal> propose_from_model(const TransferFunction& model,
                                                const PidSettings& controller,
                                                const ExperimentSettings& experiment,
                                                const TunerSettings& settings,
                                                const PidGains& centre, double ms_limit,
                                                double time_scale,
                                                const std::optional<MeasuredResiduals>& measured,
                                                const std::optional<PidGains>& warm_start) {
  Search s(model, controller, experiment, settings, centre, ms_limit, time_scale);
  s.experiment = model_experiment(experiment, model);
  const double c[3] = {centre.kp, centre.ki, centre.kd};
  const GainLimits& l = settings.limits;
  const double lo_abs[3] = {l.min.kp, l.min.ki, l.min.kd}, hi_abs[3] = {l.max.kp, l.max.ki, l.max.kd};
  std::array<double, 3> lo{}, hi{}, x0{};
  for (std::size_t i = 0; i < 3; ++i) {
    s.free[i] = c[i] > 0.0;
    if (!s.free[i]) continue;  // lo == hi == x0 == 0: fixed
    x0[i] = std::log(c[i]);
    const LogInterval<double> box = log_box(x0[i], lo_abs[i], hi_abs[i]);
    lo[i] = box.lo, hi[i] = box.hi;
    if (!(lo[i] <= hi[i])) return std::nullopt;
  }
  if (measured) {
    s.value(measured->gains);
    // Not the error's: it is the window's last sample, where a slow mode the fit replaced (an
    // integrator by a slow pole, say) shows most; corrected, it led Ki away by decades. Nor a
    // deviation larger than kMaxBias: a sluggish response's first reach of y* moves by seconds
    // for a fit error of 1e-4, and such a shift, carried to other gains, is noise.
    if (s.last_smooth)
      for (std::size_t i : {0, 2, 3}) {
        const double b = measured->residuals[i] - s.last_residuals[i];
        if (std::abs(b) <= kMaxBias) s.bias[i] = b;
      }
    s.best_cost = std::numeric_limits<double>::infinity();  // ranked again with the bias
  }
  // The global stage: J has many local minima (docs/TUNING.md).
  struct Point {
    double cost, iae;
    std::array<double, 3> x;
  };
  std::vector<Point> grid;
  for (int i = 0; !warm_start && i < kGridAxis * kGridAxis * kGridAxis; ++i) {
    const int idx[3] = {i % kGridAxis, i / kGridAxis % kGridAxis, i / (kGridAxis * kGridAxis)};
    std::array<double, 3> x = x0;
    bool repeat = false;
    for (std::size_t j = 0; j < 3; ++j) {
      if (!s.free[j]) {
        repeat = repeat || idx[j] > 0;  // one grid line along a fixed gain
        continue;
      }
      x[j] = lo[j] + (hi[j] - lo[j]) * idx[j] / (kGridAxis - 1);
    }
    if (repeat) continue;
    s.objective = Objective::iae;  // every grid point gets its Ms and IAE
    const double j = s.value(s.gains_at(x.data()));
    grid.push_back({j, s.last_iae, x});
  }
  // A local search (BOBYQA unless told) from x on the objective; returns its end.
  const auto local = [&](std::array<double, 3> x, Objective objective,
                         nlopt_algorithm algorithm = NLOPT_LN_BOBYQA, double first_step = 0.3) {
    s.objective = objective;
    std::array<double, 3> step{};
    for (std::size_t j = 0; j < 3; ++j) step[j] = s.free[j] ? first_step : 1.0;
    nlopt_opt opt = nlopt_create(algorithm, 3);  // lo == hi fixes a gain that is 0
    nlopt_set_lower_bounds(opt, lo.data());
    nlopt_set_upper_bounds(opt, hi.data());
    nlopt_set_initial_step(opt, step.data());
    nlopt_set_min_objective(opt, nlopt_value, &s);
    nlopt_set_xtol_abs1(opt, 1e-4);
    nlopt_set_maxeval(opt, kLocalEvaluations);
    double v = 0.0;
    nlopt_optimize(opt, x.data(), &v);
    nlopt_destroy(opt);
    return x;
  };
  std::vector<std::array<double, 3>> starts;
  if (warm_start) {
    starts.push_back(x0);
    std::array<double, 3> x = x0;
    const double w[3] = {warm_start->kp, warm_start->ki, warm_start->kd};
    for (std::size_t j = 0; j < 3; ++j)
      if (s.free[j] && w[j] > 0.0) x[j] = std::clamp(std::log(w[j]), lo[j], hi[j]);
    starts.push_back(x);
  }
  std::sort(grid.begin(), grid.end(), [](const Point& a, const Point& b) { return a.iae < b.iae; });
  for (int k = 0; k < kIaeStarts && k < static_cast<int>(grid.size()); ++k)
    if (grid[static_cast<std::size_t>(k)].iae < kTooSensitive)
      starts.push_back(local(grid[static_cast<std::size_t>(k)].x, Objective::iae));
  std::sort(grid.begin(), grid.end(), [](const Point& a, const Point& b) { return a.cost < b.cost; });
  for (int k = 0; k < kCostStarts && k < static_cast<int>(grid.size()); ++k)
    if (grid[static_cast<std::size_t>(k)].cost < kTooSensitive) starts.push_back(grid[static_cast<std::size_t>(k)].x);
  for (const auto& x : starts) local(x, Objective::cost);
  // Nelder–Mead from the best: J's basins are narrow ridges along which BOBYQA's quadratic
  // models stall (as the benchmark's model optimisation found).
  if (std::isfinite(s.best_cost)) {
    const PidGains b = s.best.gains;
    std::array<double, 3> x = x0;
    const double k[3] = {b.kp, b.ki, b.kd};
    for (std::size_t j = 0; j < 3; ++j)
      if (s.free[j]) x[j] = std::log(k[j]);
    local(x, Objective::cost, NLOPT_LN_NELDERMEAD, 0.05);
  }
  if (!std::isfinite(s.best_cost)) return std::nullopt;
  s.best.simulations = s.simulations;
  return s.best;
}

}  // namespace uslc
