#include "uslc/methods/case_runner.hpp"

#include <stdexcept>
#include <string>

#include "uslc/baselines/black_box.hpp"
#include "uslc/baselines/mrac.hpp"
#include "uslc/baselines/tuning_rules.hpp"

namespace uslc {

TunerSettings make_tuner_settings(const TuningCase& tc) {
  TunerSettings t;
  t.max_cycles = tc.learning.cycles;
  t.threshold = tc.learning.threshold;
  t.stop_when_target_met = tc.learning.stop_at_target;
  t.max_sensitivity = tc.learning.max_sensitivity;
  t.descents.kd_factor = tc.learning.second_start;
  t.descents.pi_factor = tc.learning.second_start_pi;
  t.descents.count = tc.learning.descents;
  t.model.proposals = tc.learning.model_proposals;
  switch (tc.learning.refinement) {
    case CaseRefinement::least_squares: t.refinement = TunerSettings::Refinement::least_squares; break;
    case CaseRefinement::nelder_mead: t.refinement = TunerSettings::Refinement::nelder_mead; break;
    case CaseRefinement::bobyqa: t.refinement = TunerSettings::Refinement::bobyqa; break;
    case CaseRefinement::probes: t.refinement = TunerSettings::Refinement::probes; break;
  }
  t.policy.alpha = tc.learning.alpha;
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
  if (options.adjust_tuner) options.adjust_tuner(run.tuner);

  // The chosen method through an environment, with a per-cycle callback.
  const auto run_method = [&](Environment& env, const CycleCallback& on_cycle) {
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
      case LearningMethod::nelder_mead:
      case LearningMethod::bobyqa:
      case LearningMethod::random: {
        const BlackBoxMethod m = run.method == LearningMethod::nelder_mead ? BlackBoxMethod::nelder_mead
                                 : run.method == LearningMethod::bobyqa    ? BlackBoxMethod::bobyqa
                                                                           : BlackBoxMethod::random;
        BlackBoxOptions bo;
        bo.seed = c.plant.seed + 1;  // the random search follows --seed too
        bo.restarts = options.black_box_restarts;
        run.result = tune_black_box(env, m, run.controller.gains, run.tuner, bo, on_cycle);
        break;
      }
      case LearningMethod::ziegler_nichols:
      case LearningMethod::simc:
      case LearningMethod::amigo: {
        const TuningRule rule = run.method == LearningMethod::ziegler_nichols ? TuningRule::ziegler_nichols
                                : run.method == LearningMethod::simc          ? TuningRule::simc
                                                                              : TuningRule::amigo;
        run.result = tune_by_rule(env, rule, run.controller.gains, run.tuner, on_cycle);
        break;
      }
      case LearningMethod::mrac:
        run.result = tune_mrac(env, run.controller.gains, run.tuner, {}, on_cycle);
        break;
    }
  };

  if (options.plant_process) {
    if (!run.morphing.empty())
      throw std::invalid_argument(c.source + ": [morphing] needs a simulated plant; a plant process changes its plant itself");
    ProcessEnvironment env(*options.plant_process, run.controller, run.experiment);
    run.simulated = false;
    // The peer's last word (bye) leaves the rig on the best gains so far, whatever ends the run.
    const CycleCallback on_cycle = [&](const CycleRecord& c) {
      if (c.accepted && !c.diverged) env.set_safe_gains(c.gains);
      if (options.on_cycle) options.on_cycle(c);
    };
    run_method(env, on_cycle);
    env.set_safe_gains(run.result.best_gains);
    return run;
  }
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

  run_method(env, on_cycle);
  return run;
}

}  // namespace uslc
