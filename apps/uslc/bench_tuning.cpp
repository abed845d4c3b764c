// uslc bench tuning: every method on the Astrom-Hagglund batch (cases/ah) and the paper's cases,
// against the best cost known for each plant (an offline optimisation with the model):
// experiments to within 5 %, final cost, IAE, overshoot, Ms; medians per method and family;
// figures per family. docs/BENCHMARKS.md, "Tuning". Beside it a robust view: only experiments
// whose loop has Ms <= 2 on the model count, against the model optimisation under Ms <= 2.

#include <fmt/format.h>

#include <algorithm>
#include <array>
#include <atomic>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <limits>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <sstream>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "commands.hpp"
#include "interrupt.hpp"
#include "uslc/baselines/black_box.hpp"
#include "uslc/io/files.hpp"
#include "uslc/report/gnuplot.hpp"
#include "uslc/experiment/batch.hpp"
#include "uslc/report/files.hpp"
#include "uslc/report/json.hpp"
#include "uslc/support/shown_input.hpp"
#include "uslc/metrics/evaluation.hpp"
#include "uslc/training/expert.hpp"
#include "uslc/tuning/ask_tell.hpp"
#include "uslc/tuning/case_file.hpp"
#include "uslc/training/plant_families.hpp"
#include "uslc/methods/case_runner.hpp"
#include "uslc/tuning/environment.hpp"

namespace uslc::cli {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

// Fine enough for the sharp sensitivity ripples of delayed loops (40 per decade missed Ms 22 by 25 %).
constexpr int kMsPointsPerDecade = 2000;
// The robust view's limit on the model's Ms: uslc's default (TunerSettings::max_sensitivity).
constexpr double kRobustMs = 2.0;
constexpr double kInf = std::numeric_limits<double>::infinity();

struct BenchTuningOptions {
  bool json = false;
  std::string out;
  std::string plants;   // comma-separated name substrings
  bool quick = false;
  int budget = 0;       // 0: 100, or 20 with --quick
  int reference_evaluations = 0;  // 0: 300, or 60 with --quick
  int threads = 0;
  std::string policy = "models/uslc-policy.json";
  std::string methods;  // comma-separated subset
  std::string refinement;  // uslc's refinement instead of the cases' (an ablation)
  std::optional<double> second_start;  // uslc's second-descent Kd factor (an ablation)
  std::optional<double> second_start_pi;  // and its Kp/Ki factor
  std::optional<int> descents;  // uslc's descents in all
  std::optional<int> model_proposals;  // uslc's model proposals in a row at most
  int peer_restarts = -1;  // Nelder-Mead's and BOBYQA's restarts (-1: until the budget is spent)
  std::string reference;  // an earlier run's JSON: its model optimisations instead of new ones
};

const std::vector<std::pair<std::string, LearningMethod>>& all_methods() {
  static const std::vector<std::pair<std::string, LearningMethod>> m = {
      {"uslc", LearningMethod::uslc},       {"nelder-mead", LearningMethod::nelder_mead},
      {"bobyqa", LearningMethod::bobyqa},   {"random", LearningMethod::random},
      {"ziegler-nichols", LearningMethod::ziegler_nichols},
      {"simc", LearningMethod::simc},       {"amigo", LearningMethod::amigo},
      {"mrac", LearningMethod::mrac}};
  return m;
}

struct Outcome {
  int experiments = 0;
  std::string stop;
  double final_cost = 0.0, iae = 0.0, iae_per_t = 0.0, overshoot = 0.0, ms = 0.0;
  PidGains gains;
  std::vector<double> trace;  // best-so-far J after each experiment
  std::optional<int> to_5pct;
  std::optional<int> to_gap;  // experiments until 95 % of the gap initial -> best known is closed
  std::optional<int> to_nm;   // experiments until Nelder-Mead's final cost is reached
  // The robust view: best-so-far J over the experiments that did not diverge and whose loop has
  // Ms <= kRobustMs on the model, +inf before the first; empty for a plant without a model.
  std::vector<double> robust_trace;
  PidGains robust_gains;  // the robust best (meaningful only if robust_trace ends finite)
  double robust_ms = std::numeric_limits<double>::quiet_NaN();
  std::optional<int> robust_to_5pct, robust_to_nm;
  double robust_final_cost() const { return robust_trace.empty() ? std::numeric_limits<double>::quiet_NaN() : robust_trace.back(); }
  bool robust_found() const { return !robust_trace.empty() && std::isfinite(robust_trace.back()); }
};

//! 1-based index of the first experiment whose best-so-far J is <= level.
std::optional<int> first_at_or_below(const std::vector<double>& trace, double level) {
  for (std::size_t e = 0; e < trace.size(); ++e)
    if (trace[e] <= level) return static_cast<int>(e) + 1;
  return std::nullopt;
}

//! The same on a robust trace: the first finite best-so-far J <= level (level may be +inf: then
//! the first robust experiment).
std::optional<int> first_robust_at_or_below(const std::vector<double>& trace, double level) {
  for (std::size_t e = 0; e < trace.size(); ++e)
    if (std::isfinite(trace[e]) && trace[e] <= level) return static_cast<int>(e) + 1;
  return std::nullopt;
}

struct PlantRun {
  std::string name, family, description, source;
  TuningCase tc;
  double time_scale = 1.0;  // window / 15 (the cases' rule), for Ms's grid and IAE / T
  std::vector<Outcome> outcomes;  // per method, in the order of the methods run
  double reference_grid_cost = std::numeric_limits<double>::infinity();  // its global stage's lowest J
  double reference_cost = std::numeric_limits<double>::infinity();  // the model optimisation's
  PidGains reference_gains;
  double best_known = 0.0;
  std::string best_source;
  bool has_model = false;
  // The robust view's reference: the model optimisation under Ms <= kRobustMs, and the minimum
  // of it and every method's robust final J (NaN without a model).
  double robust_reference_cost = std::numeric_limits<double>::quiet_NaN();
  PidGains robust_reference_gains;
  double robust_reference_ms = std::numeric_limits<double>::quiet_NaN();
  double robust_best_known = std::numeric_limits<double>::quiet_NaN();
  std::string robust_best_source;
};

std::vector<std::string> split(const std::string& text) {
  std::vector<std::string> out;
  std::stringstream ss(text);
  for (std::string item; std::getline(ss, item, ',');)
    if (!item.empty()) out.push_back(item);
  return out;
}

//! The batch: cases/ah/*.toml (family = the second token of the name) and the paper's cases.
std::vector<PlantRun> load_batch(const BenchTuningOptions& o) {
  std::vector<fs::path> files;
  const fs::path ah = find_data_file("cases/ah");
  for (const auto& e : fs::directory_iterator(ah))
    if (e.path().extension() == ".toml") files.push_back(e.path());
  std::sort(files.begin(), files.end());
  for (const char* paper : {"cases/g1-paper.toml", "cases/g2a.toml", "cases/g2b.toml"})
    files.push_back(find_data_file(paper));
  const auto filters = split(o.plants);
  std::vector<PlantRun> out;
  for (const auto& f : files) {
    PlantRun p;
    p.tc = load_case(f);
    p.name = p.tc.name;
    if (!filters.empty() &&
        std::none_of(filters.begin(), filters.end(), [&](const std::string& s) { return p.name.find(s) != std::string::npos; }))
      continue;
    if (p.name.rfind("ah-", 0) == 0) {
      const auto dash = p.name.find('-', 3);
      p.family = p.name.substr(3, dash == std::string::npos ? std::string::npos : dash - 3);
    } else {
      p.family = "paper";
    }
    p.description = p.tc.description;
    p.source = fs::relative(f, fs::path(find_data_file("cases")).parent_path()).string();
    p.time_scale = (p.tc.experiment.duration - p.tc.experiment.t0) / 15.0;
    out.push_back(std::move(p));
  }
  if (out.empty()) throw UsageError("--plants: no plant of the batch matches '" + shown_input(o.plants) + "'");
  return out;
}

//! The same budget and no early stop for every method: each uses all its experiments.
void full_budget(TunerSettings& t, int budget) {
  t.max_cycles = budget;
  t.threshold = 0.0;
  t.stop_when_target_met = false;
  t.verification.enabled = false;  // the bench measures learning; a settled run stops early
}

//! A run that stopped early (settled) keeps its final J for the rest of the budget.
void hold_to_budget(std::vector<double>& trace, int budget) {
  if (!trace.empty() && static_cast<int>(trace.size()) < budget)
    trace.resize(static_cast<std::size_t>(budget), trace.back());
}

Outcome measure(const PlantRun& p, const CaseRun& run) {
  Outcome o;
  const TuningResult& r = run.result;
  o.experiments = r.experiments;
  o.stop = stop_text(r);
  o.final_cost = r.best_cost;
  o.gains = r.best_gains;
  o.iae = r.best.integral.iae;
  o.iae_per_t = o.iae / (std::abs(run.experiment.amplitude) * p.time_scale);
  o.overshoot = r.best.standard.overshoot;
  const auto& tf = run.plant.transfer_function();
  o.ms = tf ? max_sensitivity(*tf, r.best_gains, p.time_scale, kMsPointsPerDecade)
             : std::numeric_limits<double>::quiet_NaN();
  for (const auto& c : r.history) o.trace.push_back(c.best_cost);
  if (tf) {
    // Ms only for the experiments that would lower the robust best: the others cannot change
    // the trace, so the result is that of screening every experiment.
    double best = kInf;
    for (const auto& c : r.history) {
      if (!c.diverged && std::isfinite(c.cost) && c.cost < best) {
        const double ms = max_sensitivity(*tf, c.gains, p.time_scale, kMsPointsPerDecade);
        if (ms <= kRobustMs) best = c.cost, o.robust_gains = c.gains, o.robust_ms = ms;
      }
      o.robust_trace.push_back(best);
    }
  }
  if (r.stop_reason == StopReason::settled) {
    hold_to_budget(o.trace, run.tuner.max_cycles);
    hold_to_budget(o.robust_trace, run.tuner.max_cycles);
  }
  return o;
}

struct RobustOptimum {
  double cost = kInf;
  PidGains gains;
  double ms = std::numeric_limits<double>::quiet_NaN();
};

//! One run of the robust model optimisation: BOBYQA over ln K from the start (the box of
//! tune_black_box: +-2 decades inside the tuner's limits; N fixed) for at most evaluations
//! simulated experiments, each evaluated as the tuner does, on the merit J if the loop is robust
//! (not diverged, Ms <= kRobustMs on the model) and 1e3 (1 + Ms - kRobustMs) otherwise (above
//! every J of the batch, falling towards the robust region). Keeps the best robust point in best.
void robust_optimise(const PlantRun& p, const Plant& plant, const TransferFunction& tf,
                     const TunerSettings& t, const PidGains& from, int evaluations, RobustOptimum& best) {
  const double k0[3] = {from.kp, from.ki, from.kd};
  const GainLimits& l = t.limits;
  const double lo_abs[3] = {l.min.kp, l.min.ki, l.min.kd}, hi_abs[3] = {l.max.kp, l.max.ki, l.max.kd};
  const double half = std::log(10.0) * BlackBoxOptions{}.box_decades;
  std::array<double, 3> x0{}, lo{}, hi{};
  double step = BlackBoxOptions{}.initial_step;
  for (int i = 0; i < 3; ++i) {
    x0[i] = std::log(k0[i]);
    lo[i] = x0[i] - half, hi[i] = x0[i] + half;
    if (lo_abs[i] > 0.0) lo[i] = std::max(lo[i], std::log(lo_abs[i]));
    hi[i] = std::min(hi[i], std::log(hi_abs[i]));
    if (!(lo[i] <= x0[i] && x0[i] <= hi[i])) return;  // a start outside the limits
    step = std::min(step, 0.49 * (hi[i] - lo[i]));
  }
  SimulatedEnvironment env(plant, make_controller(p.tc), make_experiment(p.tc));
  EvaluationOptions eo;
  eo.cost = t.cost;
  AskTellOptimiser opt(AskTellOptimiser::Algorithm::bobyqa, x0, lo, hi, step, 1e-4);
  std::array<double, 3> x{};
  for (int e = 0; e < evaluations && opt.ask(x); ++e) {
    const PidGains g{std::exp(x[0]), std::exp(x[1]), std::exp(x[2]), from.n};
    const StepResponse r = env.run(g);
    StepEvaluation ev = evaluate_response({r.t, r.y, r.u, r.t0, r.amplitude, r.duration, r.diverged}, eo);
    const double j = tuning_cost(ev, t, r.duration - r.t0, r.amplitude);
    const double ms = max_sensitivity(tf, g, p.time_scale, kMsPointsPerDecade);
    const bool robust = !r.diverged && std::isfinite(j) && ms <= kRobustMs;
    if (robust && j < best.cost) best = {j, g, ms};
    opt.tell(robust ? j : 1e3 * (1.0 + std::max(0.0, std::min(ms, 1e6) - kRobustMs)));
  }
}

//! The global stage of the reference: every gain set of a log grid of axis^3 points over
//! +-kGridDecades around a centre (K_ref, else the case's initial gains; N fixed), inside the
//! tuner's limits, evaluated with the model; the kGridKeep lowest J and the kGridKeep lowest J
//! among robust loops (Ms <= kRobustMs, with a transfer function) start the local optimisations.
//! Why: J has many local minima (docs/TUNING.md, second descent), and starts taken only from
//! the methods' results made the best known J depend on which methods and budget were run.
constexpr int kGridAxis = 7, kQuickGridAxis = 3;
constexpr double kGridDecades = 1.5;
constexpr int kGridKeep = 4;

struct GridStarts {
  std::vector<PidGains> any, robust;
  double lowest_cost = kInf;  //!< the grid's lowest J
};

GridStarts grid_starts(const PlantRun& p, const Plant& plant, const TunerSettings& t, const PidGains& centre,
                       int axis) {
  SimulatedEnvironment env(plant, make_controller(p.tc), make_experiment(p.tc));
  EvaluationOptions eo;
  eo.cost = t.cost;
  const auto& tf = plant.transfer_function();
  std::vector<std::pair<double, PidGains>> any;
  const double c[3] = {centre.kp, centre.ki, centre.kd};
  const GainLimits& l = t.limits;
  const double lo[3] = {l.min.kp, l.min.ki, l.min.kd}, hi[3] = {l.max.kp, l.max.ki, l.max.kd};
  for (int i = 0; i < axis * axis * axis; ++i) {
    const int idx[3] = {i % axis, i / axis % axis, i / (axis * axis)};
    double k[3];
    bool inside = true;
    for (int j = 0; j < 3; ++j) {
      k[j] = c[j] * std::pow(10.0, kGridDecades * (2.0 * idx[j] / (axis - 1) - 1.0));
      inside = inside && k[j] > 0.0 && k[j] >= lo[j] && k[j] <= hi[j];
    }
    if (!inside) continue;
    const PidGains g{k[0], k[1], k[2], centre.n};
    const StepResponse r = env.run(g);
    if (r.diverged) continue;
    StepEvaluation ev = evaluate_response({r.t, r.y, r.u, r.t0, r.amplitude, r.duration, r.diverged}, eo);
    const double j = tuning_cost(ev, t, r.duration - r.t0, r.amplitude);
    if (!std::isfinite(j)) continue;
    any.emplace_back(j, g);
  }
  std::sort(any.begin(), any.end(), [](const auto& a, const auto& b) { return a.first < b.first; });
  GridStarts out;
  if (!any.empty()) out.lowest_cost = any.front().first;
  // Ms in ascending J until kGridKeep robust points: the same starts as screening every point.
  for (const auto& [j, g] : any) {
    if (out.any.size() < kGridKeep) out.any.push_back(g);
    if (tf && out.robust.size() < kGridKeep && max_sensitivity(*tf, g, p.time_scale, kMsPointsPerDecade) <= kRobustMs)
      out.robust.push_back(g);
    if (out.any.size() == kGridKeep && (!tf || out.robust.size() == kGridKeep)) break;
  }
  return out;
}

double median(std::vector<double> v) {
  std::erase_if(v, [](double x) { return std::isnan(x); });
  if (v.empty()) return std::numeric_limits<double>::quiet_NaN();
  std::sort(v.begin(), v.end());
  const std::size_t n = v.size();
  return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

json number_or_null(double v) { return std::isfinite(v) ? json(v) : json(nullptr); }

//! The robust view's medians over the plants with a model (the others have no Ms): as medians(),
//! a plant that never gets there (or never has a robust experiment) counts as infinitely many.
json robust_medians(const std::vector<const PlantRun*>& plants, std::size_t m) {
  std::vector<double> e, nm, c, ms;
  int reached = 0, reached_nm = 0, found = 0, with_model = 0;
  const auto count = [](const std::optional<int>& v) { return v ? double(*v) : kInf; };
  for (const auto* p : plants) {
    if (!p->has_model) continue;
    const Outcome& o = p->outcomes[m];
    ++with_model;
    e.push_back(count(o.robust_to_5pct)), nm.push_back(count(o.robust_to_nm));
    reached += o.robust_to_5pct.has_value(), reached_nm += o.robust_to_nm.has_value();
    found += o.robust_found();
    c.push_back(o.robust_final_cost());
    if (o.robust_found()) ms.push_back(o.robust_ms);
  }
  return {{"plants", with_model},
          {"plants_with_robust_experiment", found},
          {"experiments_to_5pct", number_or_null(median(e))},
          {"reached_5pct", reached},
          {"experiments_to_nelder_mead_final", number_or_null(median(nm))},
          {"reached_nelder_mead_final", reached_nm},
          {"final_cost", number_or_null(median(c))},
          {"ms", number_or_null(median(ms))},
          {"max_ms", number_or_null(ms.empty() ? NAN : *std::max_element(ms.begin(), ms.end()))}};
}

//! Medians over a set of plants for one method: experiments to 5 % counts a plant that never got
//! there as infinitely many (so the median is null if most did not).
json medians(const std::vector<const PlantRun*>& plants, std::size_t m) {
  std::vector<double> e, gap, nm, c, iae, os, ms;
  int reached = 0;
  const auto count = [](const std::optional<int>& v) {
    return v ? double(*v) : std::numeric_limits<double>::infinity();
  };
  for (const auto* p : plants) {
    const Outcome& o = p->outcomes[m];
    e.push_back(count(o.to_5pct)), gap.push_back(count(o.to_gap)), nm.push_back(count(o.to_nm));
    reached += o.to_5pct.has_value();
    c.push_back(o.final_cost), iae.push_back(o.iae_per_t), os.push_back(o.overshoot), ms.push_back(o.ms);
  }
  json robust = robust_medians(plants, m);
  return {{"experiments_to_5pct", number_or_null(median(e))},
          {"reached_5pct", reached},
          {"experiments_to_95pct_gap", number_or_null(median(gap))},
          {"experiments_to_nelder_mead_final", number_or_null(median(nm))},
          {"plants", plants.size()},
          {"final_cost", number_or_null(median(c))},
          {"iae", number_or_null(median(iae))},
          {"overshoot", number_or_null(median(os))},
          {"ms", number_or_null(median(ms))},
          {"max_ms", number_or_null(ms.empty() ? NAN : *std::max_element(ms.begin(), ms.end()))},
          {"robust", robust}};
}

//! gnuplot: median over the family's plants of best-so-far J / best known J against experiments.
void family_figure(const fs::path& dir, const std::string& family, const std::vector<const PlantRun*>& plants,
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
      gnuplot_string(fmt::format("family {} ({} plants): median best-so-far J / best known J", family, plants.size())));
  for (std::size_t m = 0; m < methods.size(); ++m)
    gp += fmt::format("{}{} using 1:{} with lines lw {} title {} noenhanced", m ? ", " : "", gnuplot_string(data),
                      m + 2, methods[m] == "uslc" ? 3 : 1.5, gnuplot_string(methods[m]));
  gp += ", 1.05 with lines dt 2 lc rgb 'gray' title 'within 5 %'\n";
  run_gnuplot(dir, gp, "bench tuning: the figure family-" + family + ".svg");
}

//! The expert's robust reference K_ref (training/expert.hpp: min IAE with Ms <= 1.6, overshoot
//! <= 10 %, on the model): a third start of the model optimisation. nullopt for a plant without
//! a transfer function or if the expert fails.
std::optional<PidGains> expert_reference(const PlantRun& p, const Plant& plant, bool quick) {
  const auto& tf = plant.transfer_function();
  if (!tf) return std::nullopt;
  PlantSample sample{PlantFamily::lag_chain, "bench", plant, *tf, 1.0, p.time_scale, p.name};
  const auto dc = plant.dc_gain();
  sample.gain = dc && std::isfinite(*dc) && *dc != 0.0 ? std::abs(*dc) : 1.0;
  ExpertOptions eo;
  eo.keep_history = false;
  eo.refine_evaluations = 0;  // stage 2 (the dataset's target) is not needed here
  if (quick) eo.random_starts = 32, eo.local_starts = 1, eo.local_evaluations = 40;
  try {
    PidGains g = run_expert(sample, 1, eo).reference;
    g.n = p.tc.controller.gains.n;  // the case's filter, as every method
    return g;
  } catch (const std::exception&) {
    return std::nullopt;
  }
}

//! The model optimisation of one plant (the best known J's offline part), into p's reference
//! fields: BOBYQA from the initial gains, from the best gains any method found, from the
//! expert's reference K_ref and from the grid's lowest points (3^3 with --quick), then
//! Nelder-Mead from each of their ends. The robust view's: BOBYQA with the model on J under
//! Ms <= kRobustMs, from the initial gains, every method's robust best, K_ref and the grid's
//! lowest robust points (each distinct start once).
void optimise_reference(PlantRun& p, const Plant& plant, const BenchTuningOptions& o, int ref_evals) {
  const TuningCase& tc = p.tc;
  TunerSettings t = make_tuner_settings(tc);
  full_budget(t, ref_evals);
  std::vector<PidGains> starts = {make_controller(tc).gains};
  const auto best_method = std::min_element(p.outcomes.begin(), p.outcomes.end(),
                                            [](const Outcome& a, const Outcome& b) { return a.final_cost < b.final_cost; });
  if (best_method != p.outcomes.end()) starts.push_back(best_method->gains);
  const auto k_ref = expert_reference(p, plant, o.quick);
  if (k_ref) starts.push_back(*k_ref);
  const GridStarts grid = grid_starts(p, plant, t, k_ref ? *k_ref : starts[0], o.quick ? kQuickGridAxis : kGridAxis);
  starts.insert(starts.end(), grid.any.begin(), grid.any.end());
  p.reference_grid_cost = grid.lowest_cost;
  PidGains best = starts[0];
  double best_cost = kInf;
  std::vector<PidGains> ends;
  const auto optimise = [&](BlackBoxMethod m, const PidGains& from) {
    if (!(from.kp > 0 && from.ki > 0 && from.kd > 0)) return;  // a PI from a rule: no log of 0
    SimulatedEnvironment env(plant, make_controller(tc), make_experiment(tc));
    const TuningResult r = tune_black_box(env, m, from, t);
    if (r.best_cost < best_cost) best_cost = r.best_cost, best = r.best_gains;
    ends.push_back(r.best_gains);
  };
  for (const auto& s : starts) optimise(BlackBoxMethod::bobyqa, s);
  // From every end, not only the best: more starts then never give a higher J.
  for (const PidGains& e : std::vector<PidGains>(ends)) optimise(BlackBoxMethod::nelder_mead, e);
  p.reference_cost = best_cost;
  p.reference_gains = best;

  const auto& tf = plant.transfer_function();
  if (!tf) return;
  std::vector<PidGains> robust_starts = {make_controller(tc).gains};
  for (const auto& out : p.outcomes)
    if (out.robust_found()) robust_starts.push_back(out.robust_gains);
  if (k_ref) robust_starts.push_back(*k_ref);
  robust_starts.insert(robust_starts.end(), grid.robust.begin(), grid.robust.end());
  RobustOptimum robust;
  std::vector<PidGains> tried;
  for (const auto& s : robust_starts) {
    if (!(s.kp > 0 && s.ki > 0 && s.kd > 0)) continue;  // a PI from a rule: no log of 0
    if (std::any_of(tried.begin(), tried.end(), [&](const PidGains& g) {
          return g.kp == s.kp && g.ki == s.ki && g.kd == s.kd && g.n == s.n;
        }))
      continue;  // deterministic: the same start gives the same run
    tried.push_back(s);
    robust_optimise(p, plant, *tf, t, s, ref_evals, robust);
  }
  p.robust_reference_cost = robust.cost;
  p.robust_reference_gains = robust.gains;
  p.robust_reference_ms = robust.ms;
}

//! The model optimisations of an earlier run (its --json or --out JSON), by plant name: to
//! score tuner variants against the same references in a fraction of the time. A plant missing
//! from it, or a file that is not such a run, is an error.
struct SavedReference {
  double grid_cost = kInf, cost = kInf, robust_cost = std::numeric_limits<double>::quiet_NaN();
  double robust_ms = std::numeric_limits<double>::quiet_NaN();
  PidGains gains, robust_gains;
};

std::map<std::string, SavedReference> load_references(const std::string& path) {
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
    throw UsageError("--reference: " + path + " is not the JSON of uslc bench tuning (no \"plants\" array)");
  const auto number = [](const json& v) { return v.is_number() ? v.get<double>() : std::numeric_limits<double>::quiet_NaN(); };
  const auto gains = [](const json& v) {
    return v.is_object() ? PidGains{v.at("kp").get<double>(), v.at("ki").get<double>(), v.at("kd").get<double>(),
                                    v.at("n").get<double>()}
                         : PidGains{};
  };
  std::map<std::string, SavedReference> out;
  try {
    for (const json& p : j["plants"]) {
      SavedReference r;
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

int bench_tuning(const BenchTuningOptions& o) {
  install_interrupt_handlers();
  const int budget = o.budget > 0 ? o.budget : (o.quick ? 20 : 100);
  const int ref_evals = o.reference_evaluations > 0 ? o.reference_evaluations : (o.quick ? 60 : 300);
  std::vector<std::pair<std::string, LearningMethod>> methods;
  if (o.methods.empty()) {
    methods = all_methods();
  } else {
    for (const auto& name : split(o.methods)) {
      const auto it = std::find_if(all_methods().begin(), all_methods().end(), [&](const auto& m) { return m.first == name; });
      if (it == all_methods().end()) throw UsageError("--methods: unknown method '" + shown_input(name) + "'");
      methods.push_back(*it);
    }
  }
  std::vector<std::string> method_names;
  for (const auto& m : methods) method_names.push_back(m.first);
  std::optional<CaseRefinement> refinement;
  if (!o.refinement.empty()) {
    const std::pair<const char*, CaseRefinement> names[] = {
        {"least-squares", CaseRefinement::least_squares}, {"nelder-mead", CaseRefinement::nelder_mead},
        {"bobyqa", CaseRefinement::bobyqa}, {"probes", CaseRefinement::probes}};
    const auto it = std::find_if(std::begin(names), std::end(names),
                                 [&](const auto& n) { return o.refinement == n.first; });
    if (it == std::end(names)) throw UsageError("--refinement: unknown refinement '" + o.refinement + "'");
    refinement = it->second;
  }
  std::vector<PlantRun> plants = load_batch(o);
  std::optional<Policy> policy;
  if (std::find(method_names.begin(), method_names.end(), "uslc") != method_names.end())
    policy = Policy::load(find_data_file(o.policy));
  // The output folder is checked (and its temporary sibling made) before the first experiment.
  if (!o.reference.empty() && !o.out.empty() && inside_folder(o.reference, o.out))
    throw UsageError("--reference " + o.reference + " is inside --out " + o.out +
                     ", which the run replaces whole: copy it elsewhere first");
  std::optional<StagedFolder> out;
  if (!o.out.empty()) out.emplace(o.out, "--out", std::vector<std::string>{"bench-tuning.json"});

  const std::map<std::string, SavedReference> saved =
      o.reference.empty() ? std::map<std::string, SavedReference>{} : load_references(o.reference);
  for (const auto& p : plants)
    if (!o.reference.empty() && !saved.count(p.name))
      throw UsageError("--reference: " + o.reference + " has no plant " + p.name);

  // Every (plant, method) run is independent: one task each.
  for (auto& p : plants) p.outcomes.resize(methods.size());
  std::mutex progress;
  std::atomic<int> done{0};
  const std::size_t tasks = plants.size() * methods.size();
  parallel_for(tasks, [&](std::size_t k) {
    PlantRun& p = plants[k / methods.size()];
    const std::size_t m = k % methods.size();
    RunCaseOptions ro;
    ro.method = methods[m].second;
    ro.policy = policy;
    ro.black_box_restarts = o.peer_restarts;
    ro.adjust_tuner = [budget, &o](TunerSettings& t) {
      full_budget(t, budget);
      if (o.second_start) t.descents.kd_factor = *o.second_start;
      if (o.second_start_pi) t.descents.pi_factor = *o.second_start_pi;
      if (o.descents) t.descents.count = *o.descents;
      if (o.model_proposals) t.model.proposals = *o.model_proposals;
    };
    TuningCase tc = p.tc;
    tc.learning.cycles = budget;
    if (refinement) tc.learning.refinement = *refinement;
    ro.on_cycle = [](const CycleRecord&) { throw_if_interrupted(); };
    const CaseRun run = run_case(tc, ro);
    p.outcomes[m] = measure(p, run);
    const std::lock_guard lock(progress);
    std::cerr << fmt::format("[{}/{}] {:18s} {:16s} J {:.4g} -> {:.4g} in {} experiments, Ms {:.3g}\n", ++done, tasks,
                             p.name, methods[m].first, run.result.initial_cost, p.outcomes[m].final_cost,
                             p.outcomes[m].experiments, p.outcomes[m].ms);
  }, o.threads);

  // The best known cost: the model optimisation (optimise_reference, or an earlier run's) and
  // every method's final cost, whichever is lowest; the robust view's likewise.
  parallel_for(plants.size(), [&](std::size_t i) {
    throw_if_interrupted();
    PlantRun& p = plants[i];
    TuningCase tc = p.tc;
    const Plant plant = make_plant(tc);
    const auto& tf = plant.transfer_function();
    p.has_model = tf.has_value();
    if (!o.reference.empty()) {
      const SavedReference& r = saved.at(p.name);
      p.reference_grid_cost = r.grid_cost, p.reference_cost = r.cost, p.reference_gains = r.gains;
      p.robust_reference_cost = tf ? r.robust_cost : NAN;
      p.robust_reference_gains = r.robust_gains, p.robust_reference_ms = r.robust_ms;
    } else {
      optimise_reference(p, plant, o, ref_evals);
    }
    p.best_known = p.reference_cost;
    p.best_source = "model optimisation";
    for (std::size_t m = 0; m < methods.size(); ++m)
      if (p.outcomes[m].final_cost < p.best_known) p.best_known = p.outcomes[m].final_cost, p.best_source = methods[m].first;
    if (tf) {
      p.robust_best_known = std::isnan(p.robust_reference_cost) ? kInf : p.robust_reference_cost;
      p.robust_best_source = "model optimisation (Ms <= 2)";
      for (std::size_t m = 0; m < methods.size(); ++m)
        if (p.outcomes[m].robust_final_cost() < p.robust_best_known)
          p.robust_best_known = p.outcomes[m].robust_final_cost(), p.robust_best_source = methods[m].first;
      // A robust loop is a loop: if the constrained optimisation beat the unconstrained one,
      // its J is the best known (so robust best known >= best known always).
      if (p.robust_best_known < p.best_known) p.best_known = p.robust_best_known, p.best_source = p.robust_best_source;
    }
    const auto nm = std::find(method_names.begin(), method_names.end(), "nelder-mead");
    for (auto& out : p.outcomes) {
      if (out.trace.empty()) continue;
      out.to_5pct = first_at_or_below(out.trace, 1.05 * p.best_known);
      out.to_gap = first_at_or_below(out.trace, p.best_known + 0.05 * (out.trace.front() - p.best_known));
      if (nm != method_names.end())
        out.to_nm = first_at_or_below(out.trace, p.outcomes[nm - method_names.begin()].final_cost);
      if (!p.has_model) continue;
      out.robust_to_5pct = first_robust_at_or_below(out.robust_trace, 1.05 * p.robust_best_known);
      // Nelder-Mead without a robust experiment: its robust final is +inf, any robust one reaches it.
      if (nm != method_names.end())
        out.robust_to_nm = first_robust_at_or_below(out.robust_trace, p.outcomes[nm - method_names.begin()].robust_final_cost());
    }
    const std::lock_guard lock(progress);
    std::cerr << fmt::format("{:18s} best known J {:.4g} ({}), robust (Ms <= {}) {:.4g} ({})\n", p.name, p.best_known,
                             p.best_source, kRobustMs, p.robust_best_known, p.robust_best_source);
  }, o.threads);

  // JSON: plants, medians per method and per family, the targets.
  json jplants = json::array();
  for (const auto& p : plants) {
    json jm = json::object();
    for (std::size_t m = 0; m < methods.size(); ++m) {
      const Outcome& out = p.outcomes[m];
      const auto opt = [](const std::optional<int>& v) { return v ? json(*v) : json(nullptr); };
      jm[methods[m].first] = {{"experiments_to_5pct", opt(out.to_5pct)},
                              {"experiments_to_95pct_gap", opt(out.to_gap)},
                              {"experiments_to_nelder_mead_final", opt(out.to_nm)},
                              {"experiments", out.experiments},
                              {"final_cost", out.final_cost},
                              {"iae", out.iae},
                              {"iae_per_t", out.iae_per_t},
                              {"overshoot", number_or_null(out.overshoot)},
                              {"ms", number_or_null(out.ms)},
                              {"gains", to_json(out.gains)},
                              {"stop_reason", out.stop},
                              {"trace", out.trace}};
      json robust = nullptr;  // a plant without a model has no Ms
      if (p.has_model) {
        json trace = json::array();
        for (double j : out.robust_trace) trace.push_back(number_or_null(j));
        robust = {{"experiments_to_5pct", opt(out.robust_to_5pct)},
                  {"experiments_to_nelder_mead_final", opt(out.robust_to_nm)},
                  {"final_cost", number_or_null(out.robust_final_cost())},
                  {"ms", out.robust_found() ? json(out.robust_ms) : json(nullptr)},
                  {"gains", out.robust_found() ? to_json(out.robust_gains) : json(nullptr)},
                  {"trace", trace}};
      }
      jm[methods[m].first]["robust"] = robust;
    }
    jplants.push_back({{"name", p.name}, {"family", p.family}, {"description", p.description},
                       {"case", p.source}, {"time_scale", p.time_scale}, {"best_known_cost", p.best_known},
                       {"best_known_source", p.best_source}, {"model_optimisation_cost", number_or_null(p.reference_cost)},
                       {"model_optimisation_grid_cost", number_or_null(p.reference_grid_cost)},
                       {"model_optimisation_gains", to_json(p.reference_gains)},
                       {"robust_best_known_cost", number_or_null(p.robust_best_known)},
                       {"robust_best_known_source", p.has_model ? json(p.robust_best_source) : json(nullptr)},
                       {"robust_model_optimisation_cost", number_or_null(p.robust_reference_cost)},
                       {"robust_model_optimisation_gains",
                        std::isfinite(p.robust_reference_cost) ? to_json(p.robust_reference_gains) : json(nullptr)},
                       {"robust_model_optimisation_ms", number_or_null(p.robust_reference_ms)},
                       {"methods", jm}});
  }
  std::vector<const PlantRun*> all;
  std::map<std::string, std::vector<const PlantRun*>> by_family;
  for (const auto& p : plants) all.push_back(&p), by_family[p.family].push_back(&p);
  json jmed = json::object(), jfam = json::object();
  for (std::size_t m = 0; m < methods.size(); ++m) jmed[methods[m].first] = medians(all, m);
  for (const auto& [family, list] : by_family) {
    jfam[family] = json::object();
    for (std::size_t m = 0; m < methods.size(); ++m) jfam[family][methods[m].first] = medians(list, m);
  }
  json targets = json::object();
  const auto index_of = [&](const std::string& name) -> std::optional<std::size_t> {
    const auto it = std::find(method_names.begin(), method_names.end(), name);
    return it == method_names.end() ? std::nullopt : std::optional<std::size_t>(it - method_names.begin());
  };
  // uslc's median within the fraction of the peer's. A peer that never got there (null) took
  // more than the budget, by how much is unknown: then uslc's must be within the fraction of
  // the budget itself.
  const auto ratio_met = [budget](const json& a, const json& b, double fraction) {
    if (a.is_null()) return false;
    return a.get<double>() <= fraction * (b.is_null() ? double(budget) : b.get<double>());
  };
  if (const auto u = index_of("uslc")) {
    const auto e5 = [&](const std::string& m) { return jmed[m]["experiments_to_5pct"]; };
    for (const auto& [peer, fraction] : {std::pair<std::string, double>{"nelder-mead", 1.0 / 3}, {"bobyqa", 0.5}}) {
      if (!index_of(peer)) continue;
      const json a = e5("uslc"), b = e5(peer);
      const bool met = ratio_met(a, b, fraction);
      targets["experiments_to_5pct_vs_" + peer] = {{"uslc", a}, {peer, b}, {"required_ratio", fraction}, {"met", met}};
    }
    if (index_of("nelder-mead")) {
      // Issue 4's target: Nelder-Mead's final cost (after the budget) in at most a third of it.
      const json a = jmed["uslc"]["experiments_to_nelder_mead_final"];
      targets["reaches_nelder_mead_final_in_a_third"] = {
          {"uslc", a}, {"limit", budget / 3.0}, {"met", !a.is_null() && a.get<double>() <= budget / 3.0}};
    }
    for (const std::string rule : {"simc", "amigo"}) {
      const auto r = index_of(rule);
      if (!r) continue;
      int better = 0;
      for (const auto& p : plants) better += p.outcomes[*u].final_cost <= p.outcomes[*r].final_cost;
      const double share = double(better) / double(plants.size());
      targets["final_cost_vs_" + rule] = {{"plants_at_or_below", better}, {"plants", plants.size()},
                                          {"share", share}, {"required_share", 0.8}, {"met", share >= 0.8}};
    }
    // The robust view's targets: the same ratios, on the robust counts.
    const auto r5 = [&](const std::string& m) { return jmed[m]["robust"]["experiments_to_5pct"]; };
    for (const auto& [peer, fraction] : {std::pair<std::string, double>{"nelder-mead", 1.0 / 3}, {"bobyqa", 0.5}}) {
      if (!index_of(peer)) continue;
      const json a = r5("uslc"), b = r5(peer);
      const bool met = ratio_met(a, b, fraction);
      targets["robust_experiments_to_5pct_vs_" + peer] = {{"uslc", a}, {peer, b}, {"required_ratio", fraction}, {"met", met}};
    }
    if (index_of("nelder-mead")) {
      const json a = jmed["uslc"]["robust"]["experiments_to_nelder_mead_final"];
      targets["robust_reaches_nelder_mead_final_in_a_third"] = {
          {"uslc", a}, {"limit", budget / 3.0}, {"met", !a.is_null() && a.get<double>() <= budget / 3.0}};
    }
    int ms_ok = 0;
    double ms_max = 0.0;
    for (const auto& p : plants) {
      ms_ok += p.outcomes[*u].ms <= 2.0;
      ms_max = std::max(ms_max, std::isfinite(p.outcomes[*u].ms) ? p.outcomes[*u].ms : 1e300);
    }
    targets["uslc_ms_at_most_2"] = {{"plants_ok", ms_ok}, {"plants", plants.size()}, {"max_ms", ms_max},
                                    {"met", ms_ok == int(plants.size())}};
  }
  json result = {{"medians", jmed},
                 {"families", jfam},
                 {"targets", targets},
                 {"settings", {{"budget", budget}, {"reference_evaluations", ref_evals}, {"quick", o.quick},
                               {"policy", o.policy}, {"methods", method_names},
                               {"reference", o.reference.empty() ? json(nullptr) : json(o.reference)}}},
                 {"plants", jplants}};

  if (out) {
    write_file_atomically(out->path() / "bench-tuning.json", result.dump(1) + "\n");
    for (const auto& [family, list] : by_family) family_figure(out->path(), family, list, method_names, budget);
    throw_if_interrupted();
    out->commit();
  }
  if (o.json) {
    std::cout << result.dump(2) << "\n";
    return 0;
  }
  std::cout << fmt::format("{} plants, budget {} experiments; medians over plants:\n", plants.size(), budget);
  std::cout << fmt::format("{:16s} {:>10s} {:>8s} {:>9s} {:>9s} {:>10s} {:>9s} {:>8s} {:>7s}\n", "method", "exp-to-5%",
                           "reached", "exp-95gap", "exp-to-NM", "final J", "IAE/T", "os [%]", "Ms");
  for (const auto& name : method_names) {
    const json& j = jmed[name];
    const auto f = [](const json& v, const char* spec) {
      return v.is_null() ? std::string("-") : fmt::format(fmt::runtime(spec), v.get<double>());
    };
    std::cout << fmt::format("{:16s} {:>10s} {:>8s} {:>9s} {:>9s} {:>10s} {:>9s} {:>8s} {:>7s}\n", name,
                             f(j["experiments_to_5pct"], "{:.0f}"),
                             fmt::format("{}/{}", j["reached_5pct"].get<int>(), j["plants"].get<int>()),
                             f(j["experiments_to_95pct_gap"], "{:.0f}"), f(j["experiments_to_nelder_mead_final"], "{:.0f}"),
                             f(j["final_cost"], "{:.4g}"), f(j["iae"], "{:.3g}"), f(j["overshoot"], "{:.2f}"),
                             f(j["ms"], "{:.2f}"));
  }
  std::cout << fmt::format("robust view (only experiments with Ms <= {} on the model count):\n", kRobustMs);
  std::cout << fmt::format("{:16s} {:>10s} {:>8s} {:>9s} {:>8s} {:>10s} {:>7s}\n", "method", "exp-to-5%", "reached",
                           "exp-to-NM", "reached", "final J", "Ms");
  for (const auto& name : method_names) {
    const json& j = jmed[name]["robust"];
    const auto f = [](const json& v, const char* spec) {
      return v.is_null() ? std::string("-") : fmt::format(fmt::runtime(spec), v.get<double>());
    };
    std::cout << fmt::format("{:16s} {:>10s} {:>8s} {:>9s} {:>8s} {:>10s} {:>7s}\n", name,
                             f(j["experiments_to_5pct"], "{:.0f}"),
                             fmt::format("{}/{}", j["reached_5pct"].get<int>(), j["plants"].get<int>()),
                             f(j["experiments_to_nelder_mead_final"], "{:.0f}"),
                             fmt::format("{}/{}", j["reached_nelder_mead_final"].get<int>(), j["plants"].get<int>()),
                             f(j["final_cost"], "{:.4g}"), f(j["ms"], "{:.2f}"));
  }
  for (const auto& [k, v] : targets.items())
    std::cout << fmt::format("target {}: {}\n", k, v["met"].get<bool>() ? "met" : "MISSED");
  if (!o.out.empty()) std::cout << "wrote " << o.out << "/bench-tuning.json and family-*.svg\n";
  return 0;
}

}  // namespace

Action add_bench_tuning_command(CLI::App& bench) {
  auto opt = std::make_shared<BenchTuningOptions>();
  CLI::App* cmd = bench.add_subcommand(
      "tuning", "Every tuning method on the Astrom-Hagglund batch and the paper's cases");
  cmd->add_flag("--json", opt->json, "Print one JSON object");
  cmd->add_option("--out", opt->out, "Write bench-tuning.json and one figure per family here");
  cmd->add_option("--plants", opt->plants, "Only plants whose name contains one of these (comma-separated)");
  cmd->add_flag("--quick", opt->quick, "Budget 20 experiments and a short model optimisation (CI)");
  cmd->add_option("--budget", opt->budget, "Experiments per method and plant (default 100, 20 with --quick)")
      ->check(whole_in_range(2, 10000));
  cmd->add_option("--reference-evaluations", opt->reference_evaluations,
                  "Experiments per run of the model optimisation (default 300, 60 with --quick)")
      ->check(whole_in_range(2, 100000));
  cmd->add_option("--threads", opt->threads, "Worker threads (default: all)")
      ->check(whole_in_range(0, 4096));
  cmd->add_option("--policy", opt->policy, "Policy model file of method uslc");
  cmd->add_option("--methods", opt->methods, "Only these methods (comma-separated)");
  cmd->add_option("--refinement", opt->refinement,
                  "uslc's refinement for every plant: least-squares, nelder-mead, bobyqa or probes");
  cmd->add_option("--second-start", opt->second_start,
                  "uslc's second descent from the best with Kd times this (default 4; 0 turns it off)")
      ->check(in_range(0.0, 1000.0));
  cmd->add_option("--second-start-pi", opt->second_start_pi,
                  "uslc's second descent with Kp and Ki times this (default 1.5; 1 keeps them)")
      ->check(in_range(0.01, 100.0));
  cmd->add_option("--descents", opt->descents, "uslc's descents in all, the first included (default 6; 1: no restart)")
      ->check(whole_in_range(1, 1000));
  cmd->add_option("--model-proposals", opt->model_proposals,
                  "uslc's model proposals in a row at most (default 8; 0: none)")
      ->check(whole_in_range(0, 1000));
  cmd->add_option("--peer-restarts", opt->peer_restarts,
                  "Restarts of Nelder-Mead and BOBYQA when they converge early (default -1: until the budget is spent)")
      ->check(whole_in_range(-1, 1000000));
  cmd->add_option("--reference", opt->reference,
                  "Score against the model optimisations of an earlier run (its JSON) instead of running them");
  return [cmd, opt] { return cmd->parsed() ? bench_tuning(*opt) : 2; };
}

}  // namespace uslc::cli
