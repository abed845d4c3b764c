#include "uslc/training/expert.hpp"

// GCC 12 reports a false -Wmaybe-uninitialized inside Eigen's EigenSolver (used for poles).
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"

#include <nlopt.hpp>

#include <algorithm>
#include <cmath>
#include <complex>
#include <limits>
#include <numeric>
#include <random>
#include <stdexcept>
#include <string>

#include "uslc/metrics/evaluation.hpp"

namespace uslc {
namespace {

using Complex = std::complex<double>;

constexpr double kUnstableObjective = 1e3;
constexpr double kDivergedObjective = 1e4;

//! The gain that normalises the PID gains: the smaller of |G(0)| and |G(j/T)| (either one if
//! the other is 0 or infinite): the plant's gain near where the loop must cross over.
double gain_scale(const PlantSample& sample) {
  const auto usable = [](double g) { return std::isfinite(g) && g > 0.0; };
  const double g0 = std::abs(sample.model.dc_gain());
  const double g1 = std::abs(frequency_response(sample.model, 1.0 / sample.time_scale));
  if (usable(g0) && usable(g1)) return std::min(g0, g1);
  if (usable(g1)) return g1;
  return usable(g0) ? g0 : 1.0;
}

bool lti_without_delay(const PlantSample& sample) {
  return sample.plant.is_lti() && sample.plant.delay() == 0.0;
}

//! Largest real part of the closed-loop poles (delay-free LTI plants only).
double closed_loop_max_real(const PlantSample& sample, const PidGains& gains) {
  PidSettings pid;
  pid.gains = gains;
  const StateSpace loop = closed_loop_state_space(sample.plant.lti(), pid);
  double out = -std::numeric_limits<double>::infinity();
  const Eigen::VectorXcd poles = loop.a.eigenvalues();
  for (const auto& p : poles) out = std::max(out, p.real());
  return out;
}

//! The best finite objective wins; NaN counts as the worst.
double finite_or(double v, double fallback) { return std::isfinite(v) ? v : fallback; }

struct Search {
  const PlantSample& sample;
  const ExpertOptions& options;
  ExpertResult& result;
  ExperimentSettings settings;
  StepResponse buffer;
  int stage = 0;
  bool log_space_absolute = false;  // stage 2: x = ln K directly

  double reference(const double* x) {
    const PidGains g = gains_from_normalised(sample, x, options);
    double f = kDivergedObjective * 10.0;
    try {
      f = reference_objective(sample, g, settings, options, buffer);
    } catch (const std::exception&) {
      // an invalid experiment counts as the worst outcome
    }
    ++result.evaluations;
    if (options.keep_history) result.history.push_back({stage, g, f});
    return f;
  }

  double target(const double* x) {
    PidGains g = result.reference;
    g.kp = std::exp(x[0]);
    g.ki = std::exp(x[1]);
    g.kd = std::exp(x[2]);
    double f = kDivergedPenalty;
    try {
      f = finite_or(target_cost(sample.plant, g, settings, result.cost, buffer), kDivergedPenalty);
    } catch (const std::exception&) {
    }
    ++result.evaluations;
    if (options.keep_history) result.history.push_back({2, g, f});
    return f;
  }
};

double reference_thunk(unsigned n, const double* x, double* grad, void* data) {
  (void)n;
  (void)grad;  // derivative-free algorithms only
  return static_cast<Search*>(data)->reference(x);
}

double target_thunk(unsigned n, const double* x, double* grad, void* data) {
  (void)n;
  (void)grad;
  return static_cast<Search*>(data)->target(x);
}

//! BOBYQA from x within [lo, hi]; x and f updated if it improves. Never throws.
void bobyqa(nlopt::func f, void* data, std::vector<double>& x, double& fx,
            const std::vector<double>& lo, const std::vector<double>& hi, double step,
            int evaluations) {
  if (evaluations <= 0) return;
  nlopt::opt opt(nlopt::LN_BOBYQA, static_cast<unsigned>(x.size()));
  opt.set_lower_bounds(lo);
  opt.set_upper_bounds(hi);
  opt.set_min_objective(f, data);
  opt.set_maxeval(evaluations);
  opt.set_xtol_abs(1e-4);
  opt.set_ftol_rel(1e-6);
  opt.set_stopval(0.0);
  opt.set_initial_step(step);
  std::vector<double> trial = x;
  for (std::size_t i = 0; i < trial.size(); ++i) trial[i] = std::clamp(trial[i], lo[i], hi[i]);
  double ft = std::numeric_limits<double>::infinity();
  try {
    opt.optimize(trial, ft);
  } catch (const std::exception&) {
    // roundoff or a forced stop: NLopt leaves the best point found in trial/ft
    ft = opt.last_optimum_value();
  }
  if (std::isfinite(ft) && ft < fx) {
    x = trial;
    fx = ft;
  }
}

}  // namespace

void ExpertOptions::validate() const {
  const auto require = [](bool ok, const std::string& what) {
    if (!ok) throw std::invalid_argument("expert: " + what);
  };
  require(samples >= 100, "samples must be >= 100, got " + std::to_string(samples));
  require(std::isfinite(reference_window) && reference_window > 0.0,
          "reference_window must be > 0");
  require(std::isfinite(target_window) && target_window > 0.0, "target_window must be > 0");
  require(std::isfinite(filter_factor) && filter_factor > 0.0, "filter_factor must be > 0");
  require(std::isfinite(max_sensitivity) && max_sensitivity > 1.0,
          "max_sensitivity must be > 1");
  require(std::isfinite(overshoot_limit) && overshoot_limit >= 0.0,
          "overshoot_limit must be >= 0");
  require(std::isfinite(max_noise_gain) && max_noise_gain > 0.0, "max_noise_gain must be > 0");
  require(std::isfinite(overshoot_floor) && overshoot_floor >= 0.0,
          "overshoot_floor must be >= 0");
  require(std::isfinite(gain_box_decades) && gain_box_decades > 0.0,
          "gain_box_decades must be > 0");
  require(random_starts >= 1, "random_starts must be >= 1");
  require(local_starts >= 0 && local_evaluations >= 0 && refine_evaluations >= 0,
          "evaluation counts must be >= 0");
  require(std::isfinite(refine_box_decades) && refine_box_decades > 0.0,
          "refine_box_decades must be > 0");
}

PidGains gains_from_normalised(const PlantSample& sample, const double* x,
                               const ExpertOptions& options) noexcept {
  const double g = gain_scale(sample);
  const double t = sample.time_scale;
  PidGains out;
  out.kp = std::pow(10.0, x[0]) / g;
  out.ki = std::pow(10.0, x[1]) / (g * t);
  out.kd = std::pow(10.0, x[2]) * t / g;
  out.n = options.filter_factor / t;
  return out;
}

ExperimentSettings reference_settings(const PlantSample& sample, const ExpertOptions& options) {
  ExperimentSettings s;
  s.duration = options.reference_window * sample.time_scale;
  s.sample_time = s.duration / (options.samples - 1);
  s.mode = sample.plant.is_lti() && sample.plant.delay() > 0.0 ? ControllerMode::discrete
                                                              : ControllerMode::continuous;
  return s;
}

double reference_objective(const PlantSample& sample, const PidGains& gains,
                           const ExperimentSettings& settings, const ExpertOptions& options,
                           StepResponse& buffer) {
  const double t = sample.time_scale;
  if (lti_without_delay(sample)) {
    const double re = closed_loop_max_real(sample, gains);
    if (!(re < 0.0)) return kUnstableObjective * (1.0 + std::min(finite_or(re * t, 1e3), 1e3));
  }
  const Sensitivities sens = sensitivities(sample.model, gains, t);
  const double ms = sens.ms;
  const double mks = sens.mks * gain_scale(sample);
  PidSettings pid;
  pid.gains = gains;
  run_step_experiment(sample.plant, pid, settings, buffer);
  if (buffer.diverged) return kDivergedObjective;
  EvaluationOptions eval;
  eval.cost.window = settings.duration;  // not used: the cost is not part of this objective
  const StepEvaluation e = evaluate_response(buffer.sampled(), eval);
  const double iae = e.integral.iae / (std::abs(settings.amplitude) * t);
  const double os = finite_or(e.standard.overshoot / 100.0, 1e3);
  const double ms_excess = std::max(0.0, std::min(ms, 1e3) - options.max_sensitivity);
  const double os_excess = std::max(0.0, os - options.overshoot_limit);
  const double mks_excess = std::max(0.0, std::min(mks, 1e6) / options.max_noise_gain - 1.0);
  const double f = iae * (1.0 + 1000.0 * ms_excess * ms_excess + 100.0 * os_excess * os_excess +
                          10.0 * mks_excess * mks_excess);
  return finite_or(f, kDivergedObjective);
}

double target_cost(const Plant& plant, const PidGains& gains, const ExperimentSettings& settings,
                   const CostOptions& cost, StepResponse& buffer) {
  PidSettings pid;
  pid.gains = gains;
  run_step_experiment(plant, pid, settings, buffer);
  EvaluationOptions eval;
  eval.cost = cost;
  return evaluate_response(buffer.sampled(), eval).cost;
}

ExpertResult run_expert(const PlantSample& sample, std::uint64_t seed,
                        const ExpertOptions& options) {
  options.validate();
  ExpertResult result;
  Search search{sample, options, result, reference_settings(sample, options), {}, 0, false};

  // Stage 1a: seeded random points in the normalised box.
  std::mt19937_64 rng(seed);
  const double box = options.gain_box_decades;
  std::uniform_real_distribution<double> coordinate(-box, box);
  struct Start {
    std::vector<double> x;
    double f;
  };
  std::vector<Start> starts;
  starts.reserve(static_cast<std::size_t>(options.random_starts));
  for (int i = 0; i < options.random_starts; ++i) {
    std::vector<double> x(3);
    for (double& v : x) v = coordinate(rng);
    const double f = search.reference(x.data());
    starts.push_back({std::move(x), f});
  }
  std::stable_sort(starts.begin(), starts.end(),
                   [](const Start& a, const Start& b) { return a.f < b.f; });

  // Stage 1b: BOBYQA from the best few.
  search.stage = 1;
  const std::vector<double> lo(3, -box), hi(3, box);
  std::vector<double> best_x = starts.front().x;
  double best_f = starts.front().f;
  // The best points at least half a decade (in every gain's max-norm) from those already taken.
  std::vector<const Start*> chosen;
  for (const Start& s : starts) {
    if (static_cast<int>(chosen.size()) >= options.local_starts) break;
    const bool distinct = std::all_of(chosen.begin(), chosen.end(), [&](const Start* c) {
      double d = 0.0;
      for (std::size_t j = 0; j < 3; ++j) d = std::max(d, std::abs(c->x[j] - s.x[j]));
      return d >= 0.5;
    });
    if (distinct) chosen.push_back(&s);
  }
  for (const Start* start : chosen) {
    std::vector<double> x = start->x;
    double f = start->f;
    bobyqa(reference_thunk, &search, x, f, lo, hi, 0.5, options.local_evaluations);
    if (f < best_f) {
      best_f = f;
      best_x = x;
    }
  }
  result.reference = gains_from_normalised(sample, best_x.data(), options);
  result.reference_objective = best_f;
  result.reference_sensitivity = max_sensitivity(sample.model, result.reference, sample.time_scale);

  // The reference response sets the final window: target_window x its phi_tt (and at least
  // 1.5 x its 2 % settling time), never shorter than 2 T.
  PidSettings pid;
  pid.gains = result.reference;
  StepResponse& r = search.buffer;
  run_step_experiment(sample.plant, pid, search.settings, r);
  ++result.evaluations;
  {
    EvaluationOptions eval;
    eval.cost.window = search.settings.duration;
    const StepEvaluation e = evaluate_response(r.sampled(), eval);
    double window = search.settings.duration;
    if (!r.diverged && e.paper.settling_time && *e.paper.settling_time > 0.0) {
      window = options.target_window * *e.paper.settling_time;
      if (std::isfinite(e.standard.settling_time))
        window = std::max(window, 1.5 * e.standard.settling_time);
      window = std::max(window, 2.0 * sample.time_scale);
    }
    search.settings.duration = window;
    search.settings.sample_time = window / (options.samples - 1);
  }
  result.settings = search.settings;

  // Stage 2: the target is K_ref's own indicators under the final settings.
  run_step_experiment(sample.plant, pid, result.settings, r);
  ++result.evaluations;
  {
    EvaluationOptions eval;
    eval.cost.window = result.settings.duration;
    const StepEvaluation e = evaluate_response(r.sampled(), eval);
    const double amplitude = result.settings.amplitude;
    PaperTarget& target = result.target;
    const bool reached = e.paper.rise_time.has_value();
    target.overshoot = finite_or(e.paper.overshoot, 0.0);
    if (reached) target.overshoot = std::max(target.overshoot, options.overshoot_floor);
    target.error = finite_or(e.paper.error, 0.0) / amplitude;
    target.rise_time = reached ? *e.paper.rise_time : result.settings.duration;
    target.settling_time = e.paper.settling_time && *e.paper.settling_time > 0.0
                               ? *e.paper.settling_time
                               : result.settings.duration;
    target.rise_time = std::max(target.rise_time, result.settings.sample_time);
    target.settling_time = std::max(target.settling_time, result.settings.sample_time);
  }
  result.cost.target = result.target;
  result.cost.weights = options.weights;
  result.cost.scale = CostScale::relative;
  result.cost.window = result.settings.duration;
  result.cost.amplitude = result.settings.amplitude;

  search.stage = 2;
  std::vector<double> x = {std::log(result.reference.kp), std::log(result.reference.ki),
                           std::log(result.reference.kd)};
  double fx = search.target(x.data());
  const double reference_cost = fx;
  const double half = options.refine_box_decades * std::log(10.0);
  std::vector<double> lo2(3), hi2(3);
  for (int i = 0; i < 3; ++i) {
    lo2[static_cast<std::size_t>(i)] = x[static_cast<std::size_t>(i)] - half;
    hi2[static_cast<std::size_t>(i)] = x[static_cast<std::size_t>(i)] + half;
  }
  if (fx > 1e-6) bobyqa(target_thunk, &search, x, fx, lo2, hi2, 0.05, options.refine_evaluations);
  result.best = result.reference;
  result.best_cost = reference_cost;
  if (fx < reference_cost) {
    result.best.kp = std::exp(x[0]);
    result.best.ki = std::exp(x[1]);
    result.best.kd = std::exp(x[2]);
    result.best_cost = fx;
  }
  return result;
}

bool closed_loop_unstable(const PlantSample& sample, const PidGains& gains,
                          const StepResponse& response) {
  if (lti_without_delay(sample)) return !(closed_loop_max_real(sample, gains) < 0.0);
  if (response.diverged) return true;
  const std::size_t n = response.e.size();
  if (n < 10) return false;
  const auto envelope = [&](std::size_t from, std::size_t to) {
    double m = 0.0;
    for (std::size_t i = from; i < to; ++i) {
      if (!std::isfinite(response.e[i])) return std::numeric_limits<double>::infinity();
      m = std::max(m, std::abs(response.e[i]));
    }
    return m;
  };
  const double last = envelope(n - n / 5, n);
  const double before = envelope(n - 2 * (n / 5), n - n / 5);
  return last > before && last > 0.05 * std::abs(response.amplitude);
}

}  // namespace uslc

#pragma GCC diagnostic pop
