#include "uslc/methods/case_runner.hpp"

#include <cstdio>
#include <filesystem>
#include <memory>
#include <stdexcept>
#include <string>

#include "uslc/baselines/black_box.hpp"
#include "uslc/baselines/mrac.hpp"
#include "uslc/baselines/tuning_rules.hpp"
#include "uslc/tuning/data_files.hpp"
#include "uslc/tuning/resumed_environment.hpp"

namespace uslc {

TunerSettings make_tuner_settings(const TuningCase& tc) {
  TunerSettings t;
  t.max_cycles = tc.learning.cycles;
  t.threshold = tc.learning.threshold;
  t.stop_when_target_met = tc.learning.stop_at_target;
  t.max_sensitivity = tc.learning.max_sensitivity;
  t.overshoot_limit = tc.learning.overshoot_limit;
  t.safety = tc.safety;
  t.filter = tc.filter;
  t.settle.experiments = tc.learning.settle_experiments;
  t.settle.tolerance = tc.learning.settle_tolerance;
  t.verification.enabled = tc.learning.verify;
  t.verification.max_window = tc.learning.verify_max_window;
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

namespace {

//! The case's method (overrides applied) in an environment, before its verification.
TuningResult run_unverified(Environment& env, const TuningCase& c, const TunerSettings& tuner,
                        const PidGains& initial, const RunCaseOptions& options,
                        const CycleCallback& on_cycle) {
  switch (c.learning.method) {
    case LearningMethod::uslc: {
      // A copy per run: Policy::predict uses the network's workspace (one thread per Policy).
      const Policy policy = options.policy ? *options.policy
                                           : Policy::load(options.policy_path.empty()
                                                              ? find_data_file(c.learning.policy)
                                                              : options.policy_path);
      const Predictor predictor = [&policy](std::span<const double, kFeatureCount> f,
                                            std::span<double, 3> d) { policy.predict(f, d); };
      return tune(env, predictor, policy.label_space(), initial, tuner, on_cycle);
    }
    case LearningMethod::nelder_mead:
    case LearningMethod::bobyqa:
    case LearningMethod::random: {
      const BlackBoxMethod m =
          c.learning.method == LearningMethod::nelder_mead ? BlackBoxMethod::nelder_mead
          : c.learning.method == LearningMethod::bobyqa    ? BlackBoxMethod::bobyqa
                                                           : BlackBoxMethod::random;
      BlackBoxOptions bo;
      bo.seed = c.plant.seed + 1;  // the random search follows --seed too
      bo.restarts = options.black_box_restarts;
      return tune_black_box(env, m, initial, tuner, bo, on_cycle);
    }
    case LearningMethod::ziegler_nichols:
    case LearningMethod::simc:
    case LearningMethod::amigo: {
      const TuningRule rule = c.learning.method == LearningMethod::ziegler_nichols
                                  ? TuningRule::ziegler_nichols
                              : c.learning.method == LearningMethod::simc ? TuningRule::simc
                                                                          : TuningRule::amigo;
      return tune_by_rule(env, rule, initial, tuner, on_cycle);
    }
    case LearningMethod::mrac:
      return tune_mrac(env, initial, tuner, {}, on_cycle);
  }
  throw std::invalid_argument(c.source + ": unknown learning method");
}

//! The case's method, verified: tune() verifies its own result; the others' here.
TuningResult run_method(Environment& env, const TuningCase& c, const TunerSettings& tuner,
                        const PidGains& initial, const RunCaseOptions& options,
                        const CycleCallback& on_cycle) {
  TuningResult result = run_unverified(env, c, tuner, initial, options, on_cycle);
  if (c.learning.method != LearningMethod::uslc && tuner.verification.enabled)
    verify_result(env, result, tuner);
  return result;
}

//! The case with the options' method and seed.
TuningCase with_overrides(const TuningCase& tuning_case, const RunCaseOptions& options) {
  TuningCase tc = tuning_case;
  if (options.method) tc.learning.method = *options.method;
  if (tc.learning.method == LearningMethod::uslc) {
    // uslc moves ln K: a gain <= 0 would silently stay where it is. 0 is allowed on purpose only.
    const std::pair<const char*, double> gains[3] = {{"kp", tc.controller.gains.kp},
                                                     {"ki", tc.controller.gains.ki},
                                                     {"kd", tc.controller.gains.kd}};
    for (std::size_t i = 0; i < 3; ++i) {
      if (gains[i].second > 0.0 || (gains[i].second == 0.0 && tc.controller.fixed[i])) continue;
      char value[32];
      std::snprintf(value, sizeof value, "%g", gains[i].second);
      throw std::invalid_argument(
          tc.source + ": [controller] " + gains[i].first + " = " + value +
          ": method uslc needs initial gains > 0 (it tunes ln K); to hold a gain at 0 on "
          "purpose, set it to 0 and list it in fixed = [\"" +
          gains[i].first + "\"]");
    }
  }
  if (options.seed) {
    tc.plant.seed = *options.seed;
    tc.experiment.noise_seed = *options.seed;
  }
  if (options.noise_seed) tc.experiment.noise_seed = *options.noise_seed;
  return tc;
}

//! A run through a plant process resumed from options.resume: the record first, then the peer,
//! started once the record is used up with the ids after it and the best safe gains so far.
template <typename RunMethod>
void run_resumed(CaseRun& run, const RunCaseOptions& options, const RunMethod& run_method_in) {
  ProcessOptions po = *options.plant_process;
  std::vector<RecordedExperiment> record = read_transcript(options.resume);
  if (!po.log.empty()) {  // the new log holds the old one, then this run's lines
    std::error_code ec;
    std::filesystem::copy_file(options.resume, po.log, std::filesystem::copy_options::overwrite_existing, ec);
    if (ec) throw std::runtime_error("cannot copy " + options.resume.string() + " to " + po.log.string() + ": " + ec.message());
    po.append_log = true;
  }
  PidGains safe = run.controller.gains;
  ProcessEnvironment* peer = nullptr;
  ResumedEnvironment env(std::move(record), run.controller, run.experiment, [&](int done) {
    po.first_id = done + 1;
    auto live = std::make_unique<ProcessEnvironment>(po, run.controller, run.experiment);
    live->set_safe_gains(safe);
    peer = live.get();
    return live;
  });
  const CycleCallback on_cycle = [&](const CycleRecord& cycle) {
    if (cycle.accepted && !cycle.diverged) {
      safe = cycle.gains;
      if (peer) peer->set_safe_gains(safe);
    }
    // The record is served in order, first: the replayed cycles are the history's first.
    const bool replayed = env.experiments() <= env.recorded();
    run.replayed_cycles += replayed ? 1 : 0;
    if (options.on_resumed_cycle)
      options.on_resumed_cycle(cycle, replayed);
    else if (options.on_cycle)
      options.on_cycle(cycle);
  };
  run_method_in(env, on_cycle);
  if (peer) peer->set_safe_gains(run.result.best_gains);
}

}  // namespace

TuningResult run_case_in(Environment& environment, const TuningCase& tuning_case,
                         const RunCaseOptions& options) {
  const TuningCase tc = with_overrides(tuning_case, options);
  if (!tc.morphing.empty())
    throw std::invalid_argument(
        tc.source + ": [morphing] needs a simulated plant; your own plant changes itself");
  if (options.plant_process)
    throw std::invalid_argument(tc.source +
                                ": a plant process and an environment of your own are two plants");
  TunerSettings tuner = make_tuner_settings(tc);
  if (options.adjust_tuner) options.adjust_tuner(tuner);
  return run_method(environment, tc, tuner, tc.controller.gains, options, options.on_cycle);
}

CaseRun run_case(const TuningCase& tuning_case, const RunCaseOptions& options) {
  if (!options.resume.empty() && !options.plant_process)
    throw std::invalid_argument(
        "--resume needs --plant-process: a simulated run has no record to resume and repeats "
        "exactly when run again");
  TuningCase tc = with_overrides(tuning_case, options);
  Plant plant = make_plant(tc);  // Plant has no empty state: build it before the run record
  CaseRun run{tc, tc.learning.method, std::move(plant), make_controller(tc), make_experiment(tc),
              make_tuner_settings(tc), make_morphing_schedule(tc), {}};
  const TuningCase& c = run.tuning_case;
  if (options.adjust_tuner) options.adjust_tuner(run.tuner);
  const auto run_method_in = [&](Environment& env, const CycleCallback& on_cycle) {
    run.result = run_method(env, c, run.tuner, run.controller.gains, options, on_cycle);
  };

  if (options.plant_process) {
    if (!run.morphing.empty())
      throw std::invalid_argument(c.source + ": [morphing] needs a simulated plant; a plant process changes its plant itself");
    run.simulated = false;
    if (!options.resume.empty()) {
      run_resumed(run, options, run_method_in);
      return run;
    }
    ProcessEnvironment env(*options.plant_process, run.controller, run.experiment);
    // The peer's last word (bye) leaves the rig on the best gains so far, whatever ends the run.
    const CycleCallback on_cycle = [&](const CycleRecord& cycle) {
      if (cycle.accepted && !cycle.diverged) env.set_safe_gains(cycle.gains);
      if (options.on_cycle) options.on_cycle(cycle);
    };
    run_method_in(env, on_cycle);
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

  run_method_in(env, on_cycle);
  return run;
}

}  // namespace uslc
