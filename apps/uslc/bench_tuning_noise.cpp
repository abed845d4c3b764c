// uslc bench tuning --noise F [--noise-seeds N] (or --drift / --quantum): what the sensor does
// to what each method learns. The measurement is the library's methods/noise_benchmark.hpp;
// this file runs the tunes in parallel, writes JSON and prints a table.

#include <fmt/format.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdint>
#include <iostream>
#include <mutex>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "bench_tuning.hpp"
#include "commands.hpp"
#include "interrupt.hpp"
#include "uslc/experiment/batch.hpp"
#include "uslc/io/files.hpp"
#include "uslc/methods/case_runner.hpp"
#include "uslc/methods/noise_benchmark.hpp"
#include "uslc/report/json.hpp"

namespace uslc::cli {
namespace {

using nlohmann::json;

json finite_or_null(double v) { return std::isfinite(v) ? json(v) : json(nullptr); }

//! One case's runs of one method: the clean one, then one per noise seed.
struct CaseRuns {
  TuningCase tuning_case;
  LearningMethod method;
  TuningResult clean;
  std::vector<TuningResult> noisy;
};

RunCaseOptions run_options(const BenchTuningOptions& o, LearningMethod method,
                           const std::optional<Policy>& policy) {
  RunCaseOptions ro;
  ro.method = method;
  ro.policy = policy;
  ro.black_box_restarts = o.peer_restarts;
  ro.adjust_tuner = [&o](TunerSettings& t) { apply_uslc_ablations(t, o); };
  ro.on_cycle = [](const CycleRecord&) { throw_if_interrupted(); };
  return ro;
}

json outcome_json(const NoiseOutcome& n) {
  json runs = json::array();
  for (const NoisyRun& r : n.runs)
    runs.push_back({{"noise_seed", r.noise_seed},
                    {"gains", to_json(r.gains)},
                    {"experiments", r.experiments},
                    {"clean_cost", finite_or_null(r.clean_cost)},
                    {"ratio", finite_or_null(r.ratio)},
                    {"stop_reason", r.stop},
                    {"aborted", r.aborted},
                    {"unsafe", r.unsafe}});
  return {{"clean",
           {{"gains", to_json(n.clean_gains)},
            {"experiments", n.clean_experiments},
            {"window", n.window},
            {"cost", finite_or_null(n.clean_cost)}}},
          {"median_ratio", finite_or_null(n.median_ratio())},
          {"worst_ratio", finite_or_null(n.worst_ratio())},
          {"median_experiments", n.median_experiments()},
          {"runs", runs}};
}

json settings_json(const BenchTuningOptions& o, const std::vector<std::uint64_t>& seeds) {
  return {{"noise", o.sensor.noise}, {"noise_time_fraction", o.sensor.noise_time},
          {"drift", o.sensor.drift}, {"quantum", o.sensor.quantum},
          {"noise_seeds", seeds},    {"budget", o.budget > 0 ? json(o.budget) : json("the case's")},
          {"policy", o.policy}};
}

//! Runs every (case, method) clean and once per seed: one parallel task per tune.
void run_all(std::vector<CaseRuns>& all, const std::vector<std::uint64_t>& seeds,
             const BenchTuningOptions& o, const std::optional<Policy>& policy) {
  const std::size_t per_case = 1 + seeds.size();
  for (auto& c : all) c.noisy.resize(seeds.size());
  std::mutex progress;
  std::atomic<int> done{0};
  parallel_for(
      all.size() * per_case,
      [&](std::size_t k) {
        CaseRuns& c = all[k / per_case];
        const std::size_t i = k % per_case;
        TuningCase tc = c.tuning_case;
        if (o.budget > 0) tc.learning.cycles = std::min(tc.learning.cycles, o.budget);
        if (i > 0) tc = with_sensor_effects(tc, o.sensor, seeds[i - 1]);
        TuningResult run = run_case(tc, run_options(o, c.method, policy)).result;
        const std::lock_guard lock(progress);
        std::cerr << fmt::format("[{}/{}] {:18s} {:10s} {:9s} J {:.4g} in {} experiments\n", ++done,
                                 all.size() * per_case, c.tuning_case.name, to_string(c.method),
                                 i ? fmt::format("seed {}", seeds[i - 1]) : "clean", run.best_cost,
                                 run.experiments);
        if (i == 0)
          c.clean = std::move(run);
        else
          c.noisy[i - 1] = std::move(run);
      },
      o.threads);
}

//! The run's JSON: the settings, a summary per method, and every plant's outcome.
json result_json(const std::vector<CaseRuns>& all, const std::vector<NoiseOutcome>& outcomes,
                 const std::vector<LearningMethod>& methods, const BenchTuningOptions& o,
                 const std::vector<std::uint64_t>& seeds) {
  json jplants = json::array(), jsummary = json::object();
  for (std::size_t k = 0; k < all.size(); ++k)
    jplants.push_back({{"name", all[k].tuning_case.name},
                       {"method", to_string(all[k].method)},
                       {"outcome", outcome_json(outcomes[k])}});
  for (const LearningMethod m : methods) {
    std::vector<const NoiseOutcome*> of;
    std::vector<std::string> names;
    for (std::size_t k = 0; k < all.size(); ++k)
      if (all[k].method == m) of.push_back(&outcomes[k]), names.push_back(all[k].tuning_case.name);
    const NoiseSummary s = summarise_noise(of);
    jsummary[to_string(m)] = {{"plants", s.cases},
                              {"median_ratio", finite_or_null(s.median_ratio)},
                              {"geometric_mean_ratio", finite_or_null(s.geometric_mean_ratio)},
                              {"worst_ratio", finite_or_null(s.worst_ratio)},
                              {"worst_plant", names[s.worst_case]},
                              {"median_experiments", s.median_experiments}};
  }
  return {{"settings", settings_json(o, seeds)}, {"summary", jsummary}, {"plants", jplants}};
}

//! A line per plant and method, then each method's summary.
void print_result(const json& result, const std::vector<CaseRuns>& all,
                  const std::vector<NoiseOutcome>& outcomes) {
  std::cout << fmt::format("{:18s} {:10s} {:>10s} {:>6s} {:>8s} {:>8s} {:>6s}\n", "plant", "method",
                           "clean J", "exp", "median", "worst", "exp");
  for (std::size_t k = 0; k < all.size(); ++k) {
    const NoiseOutcome& n = outcomes[k];
    std::cout << fmt::format("{:18s} {:10s} {:>10.4g} {:>6d} {:>7.3g}x {:>7.3g}x {:>6g}\n",
                             all[k].tuning_case.name, to_string(all[k].method), n.clean_cost,
                             n.clean_experiments, n.median_ratio(), n.worst_ratio(),
                             n.median_experiments());
  }
  const auto g = [](const json& v) {
    return v.is_null() ? std::string("inf") : fmt::format("{:.3g}", v.get<double>());
  };
  for (const auto& [m, s] : result["summary"].items())
    std::cout << fmt::format(
        "{}: median ratio {} x, geometric mean {} x, worst {} x ({}), median experiments {:g} "
        "({} plants, {} seeds, each plant's median over seeds)\n",
        m, g(s["median_ratio"]), g(s["geometric_mean_ratio"]), g(s["worst_ratio"]),
        s["worst_plant"].get<std::string>(), s["median_experiments"].get<double>(),
        s["plants"].get<int>(), result["settings"]["noise_seeds"].size());
}

}  // namespace

int bench_tuning_noise(const BenchTuningOptions& o) {
  install_interrupt_handlers();
  if (!o.reference.empty() || o.reference_evaluations > 0 || o.quick)
    throw UsageError(
        "--reference, --reference-evaluations and --quick are for the clean run; "
        "with --noise, --drift or --quantum each plant is scored against its own "
        "clean run");
  const std::vector<LearningMethod> methods = chosen_methods(o.methods, {LearningMethod::uslc});
  std::vector<std::uint64_t> seeds;
  for (int s = 1; s <= (o.sensor.random() ? o.noise_seeds : 1); ++s) seeds.push_back(s);
  std::vector<CaseRuns> all;
  for (auto& [file, tuning_case] : load_batch_cases(o.plants))
    for (const LearningMethod m : methods) all.push_back({tuning_case, m, {}, {}});
  std::optional<Policy> policy;
  if (std::find(methods.begin(), methods.end(), LearningMethod::uslc) != methods.end())
    policy = Policy::load(find_data_file(o.policy));
  std::optional<StagedFolder> out;
  if (!o.out.empty())
    out.emplace(o.out, "--out", std::vector<std::string>{"bench-tuning-noise.json"});

  run_all(all, seeds, o, policy);
  std::vector<NoiseOutcome> outcomes;
  for (const CaseRuns& c : all)
    outcomes.push_back(score_noise_runs(c.tuning_case, c.clean, c.noisy, seeds));

  const json result = result_json(all, outcomes, methods, o, seeds);
  if (out) {
    write_file_atomically(out->path() / "bench-tuning-noise.json", result.dump(1) + "\n");
    throw_if_interrupted();
    out->commit();
  }
  if (o.json) {
    std::cout << result.dump(2) << "\n";
    return 0;
  }
  print_result(result, all, outcomes);
  if (!o.out.empty()) std::cout << "wrote " << o.out << "/bench-tuning-noise.json\n";
  return 0;
}

}  // namespace uslc::cli
