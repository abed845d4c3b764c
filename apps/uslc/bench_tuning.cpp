// uslc bench tuning: every method on the Astrom-Hagglund batch (cases/ah) and the paper's cases,
// against the best cost known for each plant (an offline optimisation with the model):
// experiments to within 5 %, final cost, IAE, overshoot, Ms; medians per method and family;
// figures per family. docs/BENCHMARKS.md, "Tuning". Beside it a robust view: only experiments
// whose loop has Ms <= 2 on the model count, against the model optimisation under Ms <= 2.
// What is decided (the reference, the scores, the medians, the targets) is the library's
// methods/tuning_benchmark.hpp; this file loads the batch, runs it, writes JSON and prints.

#include <fmt/format.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <limits>
#include <map>
#include <memory>
#include <mutex>
#include <nlohmann/json.hpp>
#include <optional>
#include <set>
#include <sstream>
#include <string>
#include <vector>

#include "bench_tuning.hpp"
#include "commands.hpp"
#include "interrupt.hpp"
#include "uslc/experiment/batch.hpp"
#include "uslc/io/files.hpp"
#include "uslc/methods/case_runner.hpp"
#include "uslc/methods/tuning_benchmark.hpp"
#include "uslc/report/files.hpp"
#include "uslc/report/gnuplot.hpp"
#include "uslc/report/json.hpp"
#include "uslc/support/shown_input.hpp"
#include "uslc/tuning/case_file.hpp"

namespace uslc::cli {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

constexpr double kInf = std::numeric_limits<double>::infinity();

//! A plant of the batch: what the report names it by, and what the library decides of it.
struct PlantRun {
  std::string name, family, description, source;
  BenchPlant bench;
};

std::vector<std::string> split(const std::string& text) {
  std::vector<std::string> out;
  std::stringstream ss(text);
  for (std::string item; std::getline(ss, item, ',');)
    if (!item.empty()) out.push_back(item);
  return out;
}

//! The batch with what the report names each plant by.
std::vector<PlantRun> load_batch(const BenchTuningOptions& o) {
  std::vector<PlantRun> out;
  for (auto& [file, tuning_case] : load_batch_cases(o.plants)) {
    PlantRun p;
    p.bench.tuning_case = std::move(tuning_case);
    p.name = p.bench.tuning_case.name;
    if (p.name.rfind("ah-", 0) == 0) {
      const auto dash = p.name.find('-', 3);
      p.family = p.name.substr(3, dash == std::string::npos ? std::string::npos : dash - 3);
    } else {
      p.family = "paper";
    }
    p.description = p.bench.tuning_case.description;
    p.source = fs::relative(file, fs::path(find_data_file("cases")).parent_path()).string();
    p.bench.time_scale = bench_time_scale(p.bench.tuning_case);
    out.push_back(std::move(p));
  }
  return out;
}

json number_or_null(double v) { return std::isfinite(v) ? json(v) : json(nullptr); }
json number_or_null(const std::optional<double>& v) { return v ? json(*v) : json(nullptr); }
json count_or_null(const std::optional<int>& v) { return v ? json(*v) : json(nullptr); }

json to_json(const RobustMedians& r) {
  return {{"plants", r.plants},
          {"plants_with_robust_experiment", r.plants_with_robust_experiment},
          {"experiments_to_5pct", number_or_null(r.experiments_to_5pct)},
          {"reached_5pct", r.reached_5pct},
          {"experiments_to_nelder_mead_final", number_or_null(r.experiments_to_nelder_mead_final)},
          {"reached_nelder_mead_final", r.reached_nelder_mead_final},
          {"final_cost", number_or_null(r.final_cost)},
          {"ms", number_or_null(r.ms)},
          {"max_ms", number_or_null(r.max_ms)}};
}

json to_json(const MethodMedians& m) {
  return {{"experiments_to_5pct", number_or_null(m.experiments_to_5pct)},
          {"reached_5pct", m.reached_5pct},
          {"experiments_to_95pct_gap", number_or_null(m.experiments_to_95pct_gap)},
          {"experiments_to_nelder_mead_final", number_or_null(m.experiments_to_nelder_mead_final)},
          {"plants", m.plants},
          {"final_cost", number_or_null(m.final_cost)},
          {"iae", number_or_null(m.iae)},
          {"overshoot", number_or_null(m.overshoot)},
          {"ms", number_or_null(m.ms)},
          {"max_ms", number_or_null(m.max_ms)},
          {"robust", to_json(m.robust)}};
}

//! One method's outcome on a plant; its robust view is null for a plant without a model (no Ms).
json to_json(const MethodOutcome& out, bool has_model) {
  json j = {{"experiments_to_5pct", count_or_null(out.to_5pct)},
            {"experiments_to_95pct_gap", count_or_null(out.to_gap)},
            {"experiments_to_nelder_mead_final", count_or_null(out.to_nm)},
            {"experiments", out.experiments},
            {"final_cost", out.final_cost},
            {"iae", out.iae},
            {"iae_per_t", out.iae_per_t},
            {"overshoot", number_or_null(out.overshoot)},
            {"ms", number_or_null(out.ms)},
            {"gains", to_json(out.gains)},
            {"stop_reason", out.stop},
            {"trace", out.trace}};
  j["robust"] = nullptr;
  if (!has_model) return j;
  json trace = json::array();
  for (double v : out.robust_trace) trace.push_back(number_or_null(v));
  j["robust"] = {{"experiments_to_5pct", count_or_null(out.robust_to_5pct)},
                 {"experiments_to_nelder_mead_final", count_or_null(out.robust_to_nm)},
                 {"final_cost", number_or_null(out.robust_final_cost())},
                 {"ms", out.robust_found() ? json(out.robust_ms) : json(nullptr)},
                 {"gains", out.robust_found() ? to_json(out.robust_gains) : json(nullptr)},
                 {"trace", trace}};
  return j;
}

json to_json(const PlantRun& run, const std::vector<std::string>& method_names) {
  const BenchPlant& p = run.bench;
  const ModelReference& r = p.reference;
  json jm = json::object();
  for (std::size_t m = 0; m < method_names.size(); ++m)
    jm[method_names[m]] = to_json(p.outcomes[m], p.has_model);
  return {{"name", run.name},
          {"family", run.family},
          {"description", run.description},
          {"case", run.source},
          {"time_scale", p.time_scale},
          {"best_known_cost", p.best_known},
          {"best_known_source", p.best_source},
          {"model_optimisation_cost", number_or_null(r.cost)},
          {"model_optimisation_grid_cost", number_or_null(r.grid_cost)},
          {"model_optimisation_gains", to_json(r.gains)},
          {"robust_best_known_cost", number_or_null(p.robust_best_known)},
          {"robust_best_known_source", p.has_model ? json(p.robust_best_source) : json(nullptr)},
          {"robust_model_optimisation_cost", number_or_null(r.robust_cost)},
          {"robust_model_optimisation_gains",
           std::isfinite(r.robust_cost) ? to_json(r.robust_gains) : json(nullptr)},
          {"robust_model_optimisation_ms", number_or_null(r.robust_ms)},
          {"methods", jm}};
}

json to_json(const BenchTargets& t) {
  json out = json::object();
  for (const RatioTarget& r : t.ratios)
    out[r.name] = {{"uslc", number_or_null(r.uslc)},
                   {r.peer, number_or_null(r.peer_value)},
                   {"required_ratio", r.required_ratio},
                   {"met", r.met}};
  for (const LimitTarget& l : t.limits)
    out[l.name] = {{"uslc", number_or_null(l.uslc)}, {"limit", l.limit}, {"met", l.met}};
  for (const ShareTarget& s : t.shares)
    out[s.name] = {{"plants_at_or_below", s.plants_at_or_below},
                   {"plants", s.plants},
                   {"share", s.share},
                   {"required_share", s.required_share},
                   {"met", s.met}};
  if (t.ms)
    out[t.ms->name] = {{"plants_ok", t.ms->plants_ok},
                       {"plants", t.ms->plants},
                       {"max_ms", t.ms->max_ms},
                       {"met", t.ms->met}};
  return out;
}

//! gnuplot: median over the family's plants of best-so-far J / best known J against experiments.
void family_figure(const fs::path& dir, const std::string& family,
                   const std::vector<const BenchPlant*>& plants,
                   const std::vector<std::string>& methods, int budget) {
  std::string csv = "experiment";
  for (const auto& m : methods) csv += "," + m;
  csv += "\n";
  for (int i = 0; i < budget; ++i) {
    csv += std::to_string(i + 1);
    for (std::size_t m = 0; m < methods.size(); ++m) {
      std::vector<double> ratios;
      for (const auto* p : plants) {
        const auto& t = p->outcomes[m].trace;
        const double j = t.empty() ? NAN : t[std::min<std::size_t>(i, t.size() - 1)];
        ratios.push_back(j / std::max(p->best_known, 1e-12));
      }
      csv += fmt::format(",{:.6g}", median(ratios));
    }
    csv += "\n";
  }
  // dir is the run's fresh temporary folder: gnuplot runs there, the script names no path.
  const std::string data = "family-" + family + ".csv";
  write_file_atomically(dir / data, csv);
  std::string gp = fmt::format(
      "set terminal svg size 900,560 dynamic enhanced font 'sans,13' background rgb 'white'\n"
      "set output {}\nset datafile separator ','\nset grid\nset key outside right\nset logscale y\n"
      "set title {} noenhanced\n"
      "set xlabel 'experiments'\nset ylabel 'J / J_{{best}}'\nplot ",
      gnuplot_string("family-" + family + ".svg"),
      gnuplot_string(fmt::format("family {} ({} plants): median best-so-far J / best known J",
                                 family, plants.size())));
  for (std::size_t m = 0; m < methods.size(); ++m)
    gp += fmt::format("{}{} using 1:{} with lines lw {} title {} noenhanced", m ? ", " : "",
                      gnuplot_string(data), m + 2, methods[m] == "uslc" ? 3 : 1.5,
                      gnuplot_string(methods[m]));
  gp += ", 1.05 with lines dt 2 lc rgb 'gray' title 'within 5 %'\n";
  run_gnuplot(dir, gp, "bench tuning: the figure family-" + family + ".svg");
}

//! The model optimisations of an earlier run (its --json or --out JSON), by plant name: to
//! score tuner variants against the same references in a fraction of the time. A plant missing
//! from it, or a file that is not such a run, is an error.
std::map<std::string, ModelReference> load_references(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw UsageError("--reference: cannot read " + path);
  const json j = [&] {
    try {
      return json::parse(in);
    } catch (const json::exception& e) {
      throw UsageError("--reference: " + path + " is not JSON: " + e.what());
    }
  }();
  if (!j.is_object() || !j.contains("plants") || !j["plants"].is_array())
    throw UsageError("--reference: " + path +
                     " is not the JSON of uslc bench tuning (no \"plants\" array)");
  const auto number = [](const json& v) {
    return v.is_number() ? v.get<double>() : std::numeric_limits<double>::quiet_NaN();
  };
  const auto gains = [](const json& v) {
    return v.is_object() ? PidGains{v.at("kp").get<double>(), v.at("ki").get<double>(),
                                    v.at("kd").get<double>(), v.at("n").get<double>()}
                         : PidGains{};
  };
  std::map<std::string, ModelReference> out;
  try {
    for (const json& p : j["plants"]) {
      ModelReference r;
      r.grid_cost = number(p.at("model_optimisation_grid_cost"));
      r.cost = number(p.at("model_optimisation_cost"));
      r.gains = gains(p.at("model_optimisation_gains"));
      r.robust_cost = number(p.at("robust_model_optimisation_cost"));
      r.robust_gains = gains(p.at("robust_model_optimisation_gains"));
      r.robust_ms = number(p.at("robust_model_optimisation_ms"));
      if (std::isnan(r.cost)) r.cost = kInf;
      out[p.at("name").get<std::string>()] = r;
    }
  } catch (const json::exception& e) {
    throw UsageError("--reference: " + path + ": a plant lacks a reference field: " + e.what());
  }
  return out;
}

std::optional<CaseRefinement> chosen_refinement(const std::string& name) {
  if (name.empty()) return std::nullopt;
  const auto r = refinement_named(name);
  if (!r) throw UsageError("--refinement: unknown refinement '" + shown_input(name) + "'");
  return r;
}

//! Every (plant, method) run: one independent task each, into the plants' outcomes.
void run_methods(std::vector<PlantRun>& plants, const std::vector<LearningMethod>& methods,
                 const BenchTuningOptions& o, int budget, const std::optional<Policy>& policy) {
  const std::optional<CaseRefinement> refinement = chosen_refinement(o.refinement);
  for (auto& p : plants) p.bench.outcomes.resize(methods.size());
  std::mutex progress;
  std::atomic<int> done{0};
  const std::size_t tasks = plants.size() * methods.size();
  parallel_for(
      tasks,
      [&](std::size_t k) {
        PlantRun& p = plants[k / methods.size()];
        const std::size_t m = k % methods.size();
        RunCaseOptions ro;
        ro.method = methods[m];
        ro.policy = policy;
        ro.black_box_restarts = o.peer_restarts;
        ro.adjust_tuner = [budget, &o](TunerSettings& t) {
          use_full_budget(t, budget);
          apply_uslc_ablations(t, o);
        };
        TuningCase tc = p.bench.tuning_case;
        tc.learning.cycles = budget;
        if (refinement) tc.learning.refinement = *refinement;
        ro.on_cycle = [](const CycleRecord&) { throw_if_interrupted(); };
        const CaseRun run = run_case(tc, ro);
        const MethodOutcome& out = p.bench.outcomes[m] = measure_outcome(p.bench, run);
        const std::lock_guard lock(progress);
        std::cerr << fmt::format(
            "[{}/{}] {:18s} {:16s} J {:.4g} -> {:.4g} in {} experiments, Ms {:.3g}\n", ++done,
            tasks, p.name, to_string(methods[m]), run.result.initial_cost, out.final_cost,
            out.experiments, out.ms);
      },
      o.threads);
}

//! Each plant's reference (optimise_reference, or the earlier run's of --reference) and score.
void score_plants(std::vector<PlantRun>& plants, const std::vector<LearningMethod>& methods,
                  const BenchTuningOptions& o, int ref_evals,
                  const std::map<std::string, ModelReference>& saved) {
  std::mutex progress;
  parallel_for(
      plants.size(),
      [&](std::size_t i) {
        throw_if_interrupted();
        BenchPlant& p = plants[i].bench;
        const Plant plant = make_plant(p.tuning_case);
        p.has_model = plant.transfer_function().has_value();
        if (!o.reference.empty()) {
          p.reference = saved.at(plants[i].name);
          if (!p.has_model) p.reference.robust_cost = std::numeric_limits<double>::quiet_NaN();
        } else {
          p.reference = optimise_reference(p, plant, ref_evals, o.quick);
        }
        score_plant(p, methods);
        const std::lock_guard lock(progress);
        std::cerr << fmt::format("{:18s} best known J {:.4g} ({}), robust (Ms <= {}) {:.4g} ({})\n",
                                 plants[i].name, p.best_known, p.best_source, kBenchRobustMs,
                                 p.robust_best_known, p.robust_best_source);
      },
      o.threads);
}

//! The two tables of medians (all experiments; the robust view) and the targets' verdicts.
void print_summary(const json& result, const std::vector<std::string>& method_names,
                   std::size_t plants, int budget) {
  const json& jmed = result["medians"];
  const auto f = [](const json& v, const char* spec) {
    return v.is_null() ? std::string("-") : fmt::format(fmt::runtime(spec), v.get<double>());
  };
  const auto of = [](const json& j, const char* reached) {
    return fmt::format("{}/{}", j[reached].get<int>(), j["plants"].get<int>());
  };
  std::cout << fmt::format("{} plants, budget {} experiments; medians over plants:\n", plants,
                           budget);
  std::cout << fmt::format("{:16s} {:>10s} {:>8s} {:>9s} {:>9s} {:>10s} {:>9s} {:>8s} {:>7s}\n",
                           "method", "exp-to-5%", "reached", "exp-95gap", "exp-to-NM", "final J",
                           "IAE/T", "os [%]", "Ms");
  for (const auto& name : method_names) {
    const json& j = jmed[name];
    std::cout << fmt::format("{:16s} {:>10s} {:>8s} {:>9s} {:>9s} {:>10s} {:>9s} {:>8s} {:>7s}\n",
                             name, f(j["experiments_to_5pct"], "{:.0f}"), of(j, "reached_5pct"),
                             f(j["experiments_to_95pct_gap"], "{:.0f}"),
                             f(j["experiments_to_nelder_mead_final"], "{:.0f}"),
                             f(j["final_cost"], "{:.4g}"), f(j["iae"], "{:.3g}"),
                             f(j["overshoot"], "{:.2f}"), f(j["ms"], "{:.2f}"));
  }
  std::cout << fmt::format("robust view (only experiments with Ms <= {} on the model count):\n",
                           kBenchRobustMs);
  std::cout << fmt::format("{:16s} {:>10s} {:>8s} {:>9s} {:>8s} {:>10s} {:>7s}\n", "method",
                           "exp-to-5%", "reached", "exp-to-NM", "reached", "final J", "Ms");
  for (const auto& name : method_names) {
    const json& j = jmed[name]["robust"];
    std::cout << fmt::format("{:16s} {:>10s} {:>8s} {:>9s} {:>8s} {:>10s} {:>7s}\n", name,
                             f(j["experiments_to_5pct"], "{:.0f}"), of(j, "reached_5pct"),
                             f(j["experiments_to_nelder_mead_final"], "{:.0f}"),
                             of(j, "reached_nelder_mead_final"), f(j["final_cost"], "{:.4g}"),
                             f(j["ms"], "{:.2f}"));
  }
  for (const auto& [k, v] : result["targets"].items())
    std::cout << fmt::format("target {}: {}\n", k, v["met"].get<bool>() ? "met" : "MISSED");
}

//! The run's JSON: plants, medians per method and per family, the targets, the settings.
json result_json(const std::vector<PlantRun>& plants, const std::vector<LearningMethod>& methods,
                 const BenchTuningOptions& o, int budget, int ref_evals) {
  std::vector<std::string> method_names;
  for (const auto m : methods) method_names.emplace_back(to_string(m));
  json jplants = json::array();
  std::vector<const BenchPlant*> all;
  std::map<std::string, std::vector<const BenchPlant*>> by_family;
  for (const auto& p : plants)
    jplants.push_back(to_json(p, method_names)), all.push_back(&p.bench),
        by_family[p.family].push_back(&p.bench);
  json jmed = json::object(), jfam = json::object();
  std::vector<MethodMedians> medians;
  for (std::size_t m = 0; m < methods.size(); ++m)
    medians.push_back(method_medians(all, m)), jmed[method_names[m]] = to_json(medians.back());
  for (const auto& [family, list] : by_family) {
    jfam[family] = json::object();
    for (std::size_t m = 0; m < methods.size(); ++m)
      jfam[family][method_names[m]] = to_json(method_medians(list, m));
  }
  return {{"medians", jmed},
          {"families", jfam},
          {"targets", to_json(decide_targets(all, methods, medians, budget))},
          {"settings",
           {{"budget", budget},
            {"reference_evaluations", ref_evals},
            {"quick", o.quick},
            {"policy", o.policy},
            {"methods", method_names},
            {"reference", o.reference.empty() ? json(nullptr) : json(o.reference)}}},
          {"plants", jplants}};
}

int bench_tuning(const BenchTuningOptions& o) {
  install_interrupt_handlers();
  const int budget = o.budget > 0 ? o.budget : (o.quick ? 20 : 100);
  const int ref_evals =
      o.reference_evaluations > 0 ? o.reference_evaluations : (o.quick ? 60 : 300);
  std::vector<LearningMethod> every;
  for (const auto& [name, method] : kLearningMethodNames) every.push_back(method);
  const std::vector<LearningMethod> methods = chosen_methods(o.methods, every);
  chosen_refinement(o.refinement);  // a bad name is refused before the first experiment
  std::vector<PlantRun> plants = load_batch(o);
  std::optional<Policy> policy;
  if (std::find(methods.begin(), methods.end(), LearningMethod::uslc) != methods.end())
    policy = Policy::load(find_data_file(o.policy));
  // The output folder is checked (and its temporary sibling made) before the first experiment.
  if (!o.reference.empty() && !o.out.empty() && inside_folder(o.reference, o.out))
    throw UsageError("--reference " + o.reference + " is inside --out " + o.out +
                     ", which the run replaces whole: copy it elsewhere first");
  std::optional<StagedFolder> out;
  if (!o.out.empty()) out.emplace(o.out, "--out", std::vector<std::string>{"bench-tuning.json"});
  const std::map<std::string, ModelReference> saved =
      o.reference.empty() ? std::map<std::string, ModelReference>{} : load_references(o.reference);
  for (const auto& p : plants)
    if (!o.reference.empty() && !saved.count(p.name))
      throw UsageError("--reference: " + o.reference + " has no plant " + p.name);

  run_methods(plants, methods, o, budget, policy);
  score_plants(plants, methods, o, ref_evals, saved);
  const json result = result_json(plants, methods, o, budget, ref_evals);
  const std::vector<std::string> method_names = result["settings"]["methods"];
  if (out) {
    write_file_atomically(out->path() / "bench-tuning.json", result.dump(1) + "\n");
    std::map<std::string, std::vector<const BenchPlant*>> by_family;
    for (const auto& p : plants) by_family[p.family].push_back(&p.bench);
    for (const auto& [family, list] : by_family)
      family_figure(out->path(), family, list, method_names, budget);
    throw_if_interrupted();
    out->commit();
  }
  if (o.json) {
    std::cout << result.dump(2) << "\n";
    return 0;
  }
  print_summary(result, method_names, plants.size(), budget);
  if (!o.out.empty()) std::cout << "wrote " << o.out << "/bench-tuning.json and family-*.svg\n";
  return 0;
}

}  // namespace

std::vector<std::pair<fs::path, TuningCase>> load_batch_cases(const std::string& plants) {
  std::vector<fs::path> files;
  const fs::path ah = find_data_file("cases/ah");
  for (const auto& e : fs::directory_iterator(ah))
    if (e.path().extension() == ".toml") files.push_back(e.path());
  std::sort(files.begin(), files.end());
  for (const char* paper : {"cases/g1-paper.toml", "cases/g2a.toml", "cases/g2b.toml"})
    files.push_back(find_data_file(paper));
  std::vector<std::pair<fs::path, TuningCase>> all;
  for (const auto& f : files) all.emplace_back(f, load_case(f));
  // An entry that is a whole name selects that plant alone (ah-resonant-w1, not also -w10).
  std::set<std::string> names;
  for (const auto& c : all) names.insert(c.second.name);
  const auto selects = [&](const std::string& entry, const std::string& name) {
    return names.count(entry) ? name == entry : name.find(entry) != std::string::npos;
  };
  const auto filters = split(plants);
  std::vector<std::pair<fs::path, TuningCase>> out;
  for (auto& c : all)
    if (filters.empty() || std::any_of(filters.begin(), filters.end(), [&](const std::string& s) {
          return selects(s, c.second.name);
        }))
      out.push_back(std::move(c));
  if (out.empty())
    throw UsageError("--plants: no plant of the batch matches '" + shown_input(plants) + "'");
  return out;
}

std::vector<LearningMethod> chosen_methods(const std::string& list,
                                           const std::vector<LearningMethod>& fallback) {
  if (list.empty()) return fallback;
  std::vector<LearningMethod> methods;
  for (const auto& name : split(list)) {
    const auto m = learning_method_named(name);
    if (!m) throw UsageError("--methods: unknown method '" + shown_input(name) + "'");
    methods.push_back(*m);
  }
  return methods;
}

void apply_uslc_ablations(TunerSettings& t, const BenchTuningOptions& o) {
  if (o.second_start) t.descents.kd_factor = *o.second_start;
  if (o.second_start_pi) t.descents.pi_factor = *o.second_start_pi;
  if (o.descents) t.descents.count = *o.descents;
  if (o.model_proposals) t.model.proposals = *o.model_proposals;
}

Action add_bench_tuning_command(CLI::App& bench) {
  auto opt = std::make_shared<BenchTuningOptions>();
  CLI::App* cmd = bench.add_subcommand(
      "tuning", "Every tuning method on the Astrom-Hagglund batch and the paper's cases");
  cmd->add_flag("--json", opt->json, "Print one JSON object");
  cmd->add_option("--out", opt->out, "Write bench-tuning.json and one figure per family here");
  cmd->add_option("--plants", opt->plants,
                  "Only these plants (comma-separated): an entry that is a plant's whole name "
                  "selects it alone, any other every plant whose name contains it");
  cmd->add_flag("--quick", opt->quick, "Budget 20 experiments and a short model optimisation (CI)");
  cmd->add_option("--budget", opt->budget,
                  "Experiments per method and plant (default 100, 20 with --quick)")
      ->check(whole_in_range(2, 10000));
  cmd->add_option("--reference-evaluations", opt->reference_evaluations,
                  "Experiments per run of the model optimisation (default 300, 60 with --quick)")
      ->check(whole_in_range(2, 100000));
  cmd->add_option("--threads", opt->threads, "Worker threads (default: all)")
      ->check(whole_in_range(0, 4096));
  cmd->add_option("--policy", opt->policy, "Policy model file of method uslc");
  cmd->add_option("--methods", opt->methods, "Only these methods (comma-separated)");
  cmd->add_option(
      "--refinement", opt->refinement,
      "uslc's refinement for every plant: least-squares, nelder-mead, bobyqa or probes");
  cmd->add_option(
         "--second-start", opt->second_start,
         "uslc's second descent from the best with Kd times this (default 4; 0 turns it off)")
      ->check(in_range(0.0, 1000.0));
  cmd->add_option("--second-start-pi", opt->second_start_pi,
                  "uslc's second descent with Kp and Ki times this (default 1.5; 1 keeps them)")
      ->check(in_range(0.01, 100.0));
  cmd->add_option("--descents", opt->descents,
                  "uslc's descents in all, the first included (default 6; 1: no restart)")
      ->check(whole_in_range(1, 1000));
  cmd->add_option("--model-proposals", opt->model_proposals,
                  "uslc's model proposals in a row at most (default 8; 0: none)")
      ->check(whole_in_range(0, 1000));
  cmd->add_option("--peer-restarts", opt->peer_restarts,
                  "Restarts of Nelder-Mead and BOBYQA when they converge early (default -1: until "
                  "the budget is spent)")
      ->check(whole_in_range(-1, 1000000));
  cmd->add_option(
      "--reference", opt->reference,
      "Score against the model optimisations of an earlier run (its JSON) instead of running them");
  cmd->add_option("--noise", opt->sensor.noise,
                  "Under measurement noise instead: each method (default uslc alone) tunes each "
                  "plant clean and with noise of this std (a fraction of the step; 0.01: 1 %) "
                  "per noise seed, with the case's own budget and stops; the gains learned are "
                  "scored on the clean plant against the clean run's")
      ->check(in_range(0.0, 10.0));
  cmd->add_option("--noise-seeds", opt->noise_seeds, "With --noise: noise seeds 1..N (default 5)")
      ->check(whole_in_range(1, 1000));
  cmd->add_option("--noise-time-fraction", opt->sensor.noise_time,
                  "With --noise: coloured noise, first order, its time constant this fraction of "
                  "each case's window (default 0: white)")
      ->check(in_range(0.0, 10.0));
  cmd->add_option("--drift", opt->sensor.drift,
                  "Under a sensor drift instead (as --noise): the output drifts by this fraction "
                  "of the step over each case's window")
      ->check(in_range(-1e6, 1e6));
  cmd->add_option("--quantum", opt->sensor.quantum,
                  "Under a sensor resolution instead (as --noise): samples rounded to multiples "
                  "of this fraction of the step")
      ->check(in_range(0.0, 1.0));
  return [cmd, opt] {
    if (!cmd->parsed()) return 2;
    if (opt->sensor.noise_time > 0.0 && !(opt->sensor.noise > 0.0))
      throw UsageError("--noise-time-fraction colours the noise of --noise, which is not set");
    return opt->sensor.any() ? bench_tuning_noise(*opt) : bench_tuning(*opt);
  };
}

}  // namespace uslc::cli
