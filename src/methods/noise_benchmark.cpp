#include "uslc/methods/noise_benchmark.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>

#include "uslc/experiment/step_experiment.hpp"
#include "uslc/methods/tuning_benchmark.hpp"
#include "uslc/metrics/evaluation.hpp"

namespace uslc {

TuningCase with_sensor_effects(TuningCase c, const SensorEffects& s, std::uint64_t noise_seed) {
  CaseExperiment& x = c.experiment;
  const double scale = std::abs(x.amplitude), window = x.duration - x.t0;
  x.noise_std = s.noise * scale;
  x.noise_seed = noise_seed;
  x.noise_time = s.noise_time * window;
  x.drift = s.drift * scale / window;
  x.quantum = s.quantum * scale;
  return c;
}

double clean_plant_cost(const TuningCase& c, const PidGains& gains, double window) {
  const Plant plant = make_plant(c);
  PidSettings pid = make_controller(c);
  pid.gains = gains;
  ExperimentSettings x = make_experiment(c);
  x.noise_std = x.noise_time = x.drift = x.quantum = 0.0;
  x.duration = x.t0 + window;
  const StepResponse r = run_step_experiment(plant, pid, x);
  if (r.diverged) return std::numeric_limits<double>::infinity();
  EvaluationOptions eo;
  eo.step_info.settling_band = c.target.settling_band;
  eo.steady_state = known_steady_state(plant, pid, x);
  const StepEvaluation e = evaluate_response(r.sampled(), eo);
  return tuning_cost(e, make_tuner_settings(c), window, x.amplitude);
}

double NoiseOutcome::median_ratio() const {
  std::vector<double> v;
  for (const auto& r : runs) v.push_back(r.ratio);
  return median(v);
}
double NoiseOutcome::worst_ratio() const {
  double w = 0.0;
  for (const auto& r : runs) w = std::max(w, r.ratio);
  return w;
}
double NoiseOutcome::median_experiments() const {
  std::vector<double> v;
  for (const auto& r : runs) v.push_back(r.experiments);
  return median(v);
}

NoiseOutcome score_noise_runs(const TuningCase& c, const TuningResult& clean,
                              const std::vector<TuningResult>& noisy,
                              const std::vector<std::uint64_t>& noise_seeds) {
  if (noisy.size() != noise_seeds.size())
    throw std::invalid_argument("score_noise_runs: one noise seed per noisy run");
  NoiseOutcome out;
  out.clean_gains = clean.best_gains;
  out.clean_experiments = clean.experiments;
  out.window = clean.window > 0.0 ? clean.window : c.experiment.duration - c.experiment.t0;
  out.clean_cost = clean_plant_cost(c, out.clean_gains, out.window);
  for (std::size_t i = 0; i < noisy.size(); ++i) {
    const TuningResult& r = noisy[i];
    NoisyRun run{noise_seeds[i], r.best_gains,          r.experiments,       0.0, 0.0,
                 stop_text(r),   r.aborted_experiments, r.unsafe_experiments};
    run.clean_cost = clean_plant_cost(c, run.gains, out.window);
    run.ratio = run.clean_cost / std::max(out.clean_cost, 1e-300);
    out.runs.push_back(run);
  }
  return out;
}

NoiseSummary summarise_noise(const std::vector<const NoiseOutcome*>& outcomes) {
  NoiseSummary s;
  s.cases = outcomes.size();
  if (outcomes.empty()) throw std::invalid_argument("summarise_noise: no case");
  std::vector<double> ratios, experiments;
  double log_sum = 0.0;
  for (std::size_t i = 0; i < outcomes.size(); ++i) {
    const double r = outcomes[i]->median_ratio();
    ratios.push_back(r);
    experiments.push_back(outcomes[i]->median_experiments());
    log_sum += std::log(std::max(r, 1e-300));
    if (i == 0 || r > s.worst_ratio) s.worst_ratio = r, s.worst_case = i;
  }
  s.median_ratio = median(ratios);
  s.geometric_mean_ratio = std::exp(log_sum / static_cast<double>(outcomes.size()));
  s.median_experiments = median(experiments);
  return s;
}

}  // namespace uslc
