#include "uslc/tuning/case_runner.hpp"

#include <stdexcept>
#include <string>

namespace uslc {

TunerSettings make_tuner_settings(const TuningCase& tc) {
  TunerSettings t;
  t.max_cycles = tc.learning.cycles;
  t.threshold = tc.learning.threshold;
  t.alpha = tc.learning.alpha;
  t.indicators = tc.target.indicators;
  t.cost = make_cost_options(tc);
  if (!tc.morphing.empty()) {
    // Operation with plant changes: keep running the learned gains and learn again when the
    // cost degrades, until the last change has been learned.
    t.monitor_experiments = tc.morphing.back().at_experiment + tc.learning.cycles;
  }
  return t;
}

CaseRun run_case(const TuningCase& tuning_case, const RunCaseOptions& options) {
  TuningCase tc = tuning_case;
  if (options.method) tc.learning.method = *options.method;
  if (options.seed) {
    tc.plant.seed = *options.seed;
    tc.experiment.noise_seed = *options.seed;
  }
  Plant plant = make_plant(tc);  // Plant has no empty state: build it before the run record
  CaseRun run{tc, tc.learning.method, std::move(plant), make_controller(tc), make_experiment(tc),
              make_tuner_settings(tc), make_morphing_schedule(tc), {}};
  const TuningCase& c = run.tuning_case;

  SimulatedEnvironment env(run.plant, run.controller, run.experiment);
  std::size_t next_change = 0;
  const CycleCallback on_cycle = [&](const CycleRecord& c) {
    if (options.on_cycle) options.on_cycle(c);
    while (next_change < run.morphing.size() && env.experiments() >= run.morphing[next_change].first) {
      env.set_plant(run.morphing[next_change].second);
      if (options.on_plant_change) options.on_plant_change(run.morphing[next_change].second);
      ++next_change;
    }
  };

  switch (run.method) {
    case LearningMethod::uslc: {
      // A copy per run: Policy::predict uses the network's workspace (one thread per Policy).
      const Policy policy = options.policy
                                ? *options.policy
                                : Policy::load(options.policy_path.empty() ? c.learning.policy
                                                                           : options.policy_path);
      const Predictor predictor = [&policy](std::span<const double, kFeatureCount> f,
                                            std::span<double, 3> d) { policy.predict(f, d); };
      run.result = tune(env, predictor, policy.label_space(), run.controller.gains, run.tuner, on_cycle);
      break;
    }
    default:
      throw std::invalid_argument("method " + std::string(to_string(run.method)) +
                                  ": this baseline is not implemented yet; only 'uslc' is available");
  }
  return run;
}

}  // namespace uslc
