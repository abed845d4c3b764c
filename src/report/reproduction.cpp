#include "uslc/report/reproduction.hpp"

#include <algorithm>
#include <cmath>
#include <cstdarg>
#include <cstdio>
#include <limits>
#include <sstream>

#include "uslc/report/json.hpp"

namespace uslc {
namespace {

std::string format(const char* spec, ...) {
  char buffer[512];
  va_list args;
  va_start(args, spec);
  std::vsnprintf(buffer, sizeof buffer, spec, args);
  va_end(args);
  return buffer;
}

//! 4 significant digits, or "-" for a missing or non-finite value.
std::string num(double v) { return std::isfinite(v) ? format("%.4g", v) : "-"; }
std::string num(const std::optional<double>& v) { return v ? num(*v) : "-"; }

double median(std::vector<double> v) {
  if (v.empty()) return std::numeric_limits<double>::quiet_NaN();
  std::sort(v.begin(), v.end());
  const std::size_t m = v.size() / 2;
  return v.size() % 2 ? v[m] : 0.5 * (v[m - 1] + v[m]);
}

//! The best J after the first `cycles` experiments.
double best_cost_within(const TuningResult& r, int cycles) {
  double best = std::numeric_limits<double>::infinity();
  for (const auto& c : r.history) {
    if (c.cycle >= cycles) break;
    best = std::min(best, c.best_cost);
  }
  return best;
}

const ReproducedCase* find_case(const Reproduction& r, std::string_view name) {
  for (const auto& c : r.cases)
    if (c.name == name) return &c;
  return nullptr;
}

std::string status(bool met) { return met ? "met" : "**missed**"; }

}  // namespace

std::optional<PaperReport> paper_report(std::string_view name) {
  // Section 5 of the paper, read number by number. Its rise and settling times are read as the
  // stepinfo ones (10-90 % rise, 2 % settling): the paper does not define them in Section 5.
  if (name == "g1-paper" || name == "g1-90-10-10") {
    PaperReport p;
    p.source = "Section 5.1.1, Figure 4";
    p.initial = name == "g1-paper" ? "(90, 3, 1), N = 100 (Section 5.1 text)" : "(90, 10, 10) (Figure 4 caption)";
    p.overshoot = 0.2;
    p.rise_time = 0.015;
    p.settling_time = 0.03;
    p.max_overshoot_during_learning = 8.0;
    p.figures = {4, 5, 6, 7};
    p.note = std::string(name == "g1-paper"
                             ? "The text of Section 5.1 gives these initial gains; the caption of Figure 4, whose "
                               "results these are, gives (90, 10, 10) (case g1-90-10-10)."
                             : "The caption of Figure 4 gives these initial gains; the text of Section 5.1 gives "
                               "(90, 3, 1) (case g1-paper).") +
             " The cost of Figure 5 \"quickly converges\"; no cycle count is given. The paper's reference best "
             "set (Section 3.3) is (32.17, 18.6, 12.36) with N = 11320; the cases keep N = 100 of Section 5.1.";
    return p;
  }
  if (name == "g1-10-1-1") {
    PaperReport p;
    p.source = "Section 5.1.2, Figure 8; cycles: Figure 9";
    p.initial = "(10, 1, 1) (Section 5.1.2)";
    p.overshoot = 0.3;
    p.rise_time = 0.005;
    p.settling_time = 1.2;
    p.max_overshoot_during_learning = 11.0;
    p.cycles = 9;
    p.figures = {8, 9, 10, 11};
    p.note = "Figure 9: the cost is near zero \"after the 9th learning\".";
    return p;
  }
  if (name == "g2a") {
    PaperReport p;
    p.source = "Section 5.2.1, Figures 13-16";
    p.initial = "not given";
    p.figures = {13, 14, 15, 16};
    p.note = "The paper states that the learned controller meets the preset indicators, with no numbers; "
             "the ~2 % overshoot target of issue 4 comes from G2B's text.";
    return p;
  }
  if (name == "g2b") {
    PaperReport p;
    p.source = "Section 5.2.2, Figure 17";
    p.initial = "not given";
    p.overshoot = 2.0;
    p.figures = {17, 18, 19, 20};
    p.note = "\"an excellent performance of 2% overshoot even after a period of learning\".";
    return p;
  }
  if (name == "morphing") {
    PaperReport p;
    p.source = "Figure 12 (the sequence); Section 5.2.2, Figures 17-18";
    p.initial = "not given";
    p.overshoot = 2.0;
    p.note = "G2B -> G2A -> G2B during operation; after the plant change the controller \"still achieves "
             "... 2% overshoot\" (Figure 17). Figure 18: the cost converges again after the change.";
    return p;
  }
  if (name == "pendulum") {
    PaperReport p;
    p.source = "Sections 2 and 4 (class (1)/(6), Theorem 1)";
    p.initial = "not given";
    p.note = "The paper's nonlinear class; Section 5 reports no nonlinear-plant numbers.";
    return p;
  }
  return std::nullopt;
}

SeedSweep summarize_seeds(std::string name, const std::vector<TuningResult>& results) {
  SeedSweep s;
  s.name = std::move(name);
  s.seeds = static_cast<int>(results.size());
  std::vector<double> costs, overshoots;
  for (std::size_t i = 0; i < results.size(); ++i) {
    const auto& r = results[i];
    if (r.converged)
      ++s.converged;
    else
      s.failed.push_back(i + 1);
    costs.push_back(r.best_cost);
    const double os = r.best.standard.overshoot;
    overshoots.push_back(os);
    if (os <= 2.0) ++s.overshoot_within_2pct;
    s.worst_overshoot = std::max(s.worst_overshoot, std::isfinite(os) ? os : std::numeric_limits<double>::infinity());
  }
  s.median_best_cost = median(costs);
  s.median_overshoot = median(overshoots);
  return s;
}

NelderMeadComparison compare_with_nelder_mead(std::string name, const TuningResult& uslc,
                                              const TuningResult& nm) {
  NelderMeadComparison c;
  c.name = std::move(name);
  c.nm_experiments = nm.experiments;
  c.nm_best_cost = nm.best_cost;
  c.nm_stop = stop_text(nm);
  c.nm_converged = nm.converged;
  c.uslc_experiments = uslc.experiments;
  c.uslc_best_cost = uslc.best_cost;
  c.uslc_stop = stop_text(uslc);
  c.uslc_converged = uslc.converged;
  for (std::size_t i = 0; i < uslc.history.size(); ++i)
    if (uslc.history[i].best_cost <= nm.best_cost) {
      c.uslc_experiments_to_nm_cost = static_cast<int>(i) + 1;
      break;
    }
  return c;
}

std::optional<double> median_experiment_ratio(const std::vector<NelderMeadComparison>& cases) {
  if (cases.empty()) return std::nullopt;
  std::vector<double> ratios;
  for (const auto& c : cases)
    ratios.push_back(c.uslc_experiments_to_nm_cost && c.nm_experiments > 0
                         ? double(*c.uslc_experiments_to_nm_cost) / c.nm_experiments
                         : std::numeric_limits<double>::infinity());
  return median(ratios);
}

std::string reproduction_markdown(const Reproduction& r) {
  std::ostringstream o;
  o << "# Reproduction of the paper's Section 5\n\n"
    << "Written by `" << r.command << "`; do not edit by hand. Every number below is measured by that run; "
    << "the tuner and the shipped policy change, so regenerate rather than edit.\n\n"
    << "- date: " << r.date << "\n- machine: " << r.machine << "\n- commit: " << r.commit << "\n";
  if (r.load_average >= 0)
    o << "- load average at the start: " << format("%.2f", r.load_average) << " on " << r.cpus << " cpus"
      << (r.load_average > 0.25 * r.cpus ? " (a busy machine: the wall times are pessimistic)" : "") << "\n";
  if (r.filtered) o << "- **only some cases were run** (`--cases`): targets of the others are not measured\n";
  o << "\nEach case of `cases/` is tuned as `uslc tune CASE.toml` tunes it (the shipped policy "
       "`models/uslc-policy.json`, the case's cost, threshold J* and budget of 100 cycles). "
       "Overshoot, rise time (10-90 %) and settling time (2 % band) are the standard `stepinfo` "
       "indicators of the learned (best) controller; phi_tr and phi_tt are the paper's eq. (2) "
       "indicators (first time y reaches y*, and 0.95 y*). \"Max overshoot while learning\" is the "
       "worst standard overshoot of all experiments of the run, the initial one included (its own overshoot "
       "in brackets). The paper does not define its rise and "
       "settling times in Section 5; they are compared with the standard ones.\n\n";

  o << "## Paper against uslc\n\n"
    << "| case | source | initial (Kp, Ki, Kd) | overshoot [%] | rise [s] | settling [s] | phi_tr [s] | phi_tt [s] "
       "| max overshoot while learning [%] | cycles | J |\n"
    << "|---|---|---|---|---|---|---|---|---|---|---|\n";
  for (const auto& c : r.cases) {
    const auto paper = paper_report(c.name);
    if (paper)
      o << "| " << c.name << " | paper: " << paper->source << " | " << paper->initial << " | " << num(paper->overshoot)
        << " | " << num(paper->rise_time) << " | " << num(paper->settling_time) << " | - | - | "
        << num(paper->max_overshoot_during_learning) << " | " << (paper->cycles ? std::to_string(*paper->cycles) : "-")
        << " | - |\n";
    const auto& res = c.result;
    const auto& s = res.best.standard;
    const auto& p = res.best.paper;
    o << "| " << c.name << " | **uslc** | " << format("(%.4g, %.4g, %.4g)", res.initial_gains.kp, res.initial_gains.ki,
                                                      res.initial_gains.kd)
      << " | " << num(s.overshoot) << " | " << num(s.rise_time) << " | " << num(s.settling_time) << " | "
      << num(p.rise_time) << " | " << num(p.settling_time) << " | " << num(res.max_overshoot_during_learning)
      << " (initial " << num(res.initial.standard.overshoot) << ") | "
      << res.cycles << (res.experiments != res.cycles ? format(" (%d experiments)", res.experiments) : "")
      << " (stop: " << stop_text(res) << ") | " << num(res.best_cost) << " |\n";
  }
  o << "\nNotes on the paper's numbers:\n\n";
  for (const auto& c : r.cases)
    if (const auto paper = paper_report(c.name)) o << "- **" << c.name << "**: " << paper->note << "\n";

  o << "\n## Each case\n\n"
    << "Each case's folder holds the tune report `uslc tune CASE.toml --out DIR` writes, without the "
       "per-sample `responses.csv` and the cost surface (not a Section 5 figure; a few MB each), and its response "
       "figure is drawn from at most 1000 samples per response, each peak kept (`uslc reproduce --keep-samples "
       "--surface` writes the full reports).\n\n";
  for (const auto& c : r.cases) {
    const auto& res = c.result;
    o << "### " << c.name << "\n\n"
      << c.description << " (`" << c.case_file << "`).\n\n"
      << "- " << (res.converged ? "converged" : "not converged") << " (stop: " << stop_text(res) << ") after "
      << res.cycles << " learning cycles, " << res.experiments << " experiments, in "
      << format("%.0f ms", c.wall_seconds * 1e3) << "\n"
      << "- J: initial " << num(res.initial_cost) << ", best within 20 cycles " << num(best_cost_within(res, 20))
      << ", learned " << num(res.best_cost) << " (J* = " << num(c.threshold) << ")\n"
      << "- gains: initial " << format("(%.6g, %.6g, %.6g)", res.initial_gains.kp, res.initial_gains.ki,
                                       res.initial_gains.kd)
      << ", learned " << format("(%.6g, %.6g, %.6g)", res.best_gains.kp, res.best_gains.ki, res.best_gains.kd)
      << ", N = " << num(res.best_gains.n) << "\n";
    if (res.relearn_events > 0) o << "- re-learning events: " << res.relearn_events << "\n";
    const auto paper = paper_report(c.name);
    const auto fig = [&](int i) {
      return paper && paper->figures[i] ? format(" (the paper's Figure %d)", paper->figures[i]) : std::string();
    };
    o << "\nResponses while learning, the learned one thick" << fig(0) << "; cost per cycle" << fig(1) << ":\n\n"
      << "![" << c.name << ": responses while learning](" << c.report_dir << "/responses.svg)\n"
      << "![" << c.name << ": cost per cycle](" << c.report_dir << "/cost.svg)\n\n"
      << "Also: [predicted update per cycle](" << c.report_dir << "/delta.svg)" << fig(2) << ", [gains per cycle]("
      << c.report_dir << "/gains.svg)" << fig(3);
    if (c.surface) o << ", [cost surface](" << c.report_dir << "/surface.svg)";
    o << ", [cycles.csv](" << c.report_dir << "/cycles.csv), [report.json](" << c.report_dir
      << "/report.json), [the report page](" << c.report_dir << "/index.html).\n\n";
  }

  if (!r.sweeps.empty()) {
    o << "## 20 % model bias over seeds\n\n"
      << "The biased cases tuned with `--seed 1..N` (the seed draws the 20 % bias of every coefficient). "
         "Success: the run converged (best J <= J* or every indicator met its target within the budget).\n\n"
      << "| case | seeds | succeeded | failed seeds | median best J | median overshoot [%] | worst overshoot [%] "
         "| overshoot <= 2 % |\n|---|---|---|---|---|---|---|---|\n";
    for (const auto& s : r.sweeps) {
      std::string failed;
      for (auto seed : s.failed) failed += (failed.empty() ? "" : ", ") + std::to_string(seed);
      o << "| " << s.name << " | " << s.seeds << " | " << s.converged << " (" << format("%.0f", 100.0 * s.converged / s.seeds)
        << " %) | " << (failed.empty() ? "-" : failed) << " | " << num(s.median_best_cost) << " | "
        << num(s.median_overshoot) << " | " << num(s.worst_overshoot) << " | " << s.overshoot_within_2pct << " |\n";
    }
    o << "\n";
  }

  o << "## USLC against Nelder-Mead\n\n";
  if (!r.nelder_mead_error.empty()) {
    o << "Not measured: " << r.nelder_mead_error << "\n\n";
  } else {
    o << "Each case tuned by USLC and by Nelder-Mead (`--method nelder-mead`) through the same Environment, "
         "each for the case's whole budget with the early stops off (threshold 0, no stop at the target), "
         "then the number of experiments after which USLC's best J is at or below the J Nelder-Mead reached "
         "in its budget (the issue's measure; ratio = that number / Nelder-Mead's experiments). The last "
         "column comes from runs with the case's stop rules: the experiments each took to the case's goal "
         "(J <= J* or every indicator on target), where it reached it.\n\n"
      << "| case | NM experiments (stop) | NM best J | USLC experiments (stop) | USLC best J | USLC experiments to NM's J "
         "| ratio | experiments to the case's goal: USLC / NM |\n"
      << "|---|---|---|---|---|---|---|---|\n";
    auto goal = [](std::optional<int> experiments) { return experiments ? std::to_string(*experiments) : std::string("-"); };
    for (const auto& c : r.nelder_mead) {
      const auto n = c.uslc_experiments_to_nm_cost;
      o << "| " << c.name << " | " << c.nm_experiments << " (" << c.nm_stop << ") | " << num(c.nm_best_cost) << " | "
        << c.uslc_experiments << " (" << c.uslc_stop << ") | " << num(c.uslc_best_cost) << " | "
        << (n ? std::to_string(*n) : std::string("not reached")) << " | "
        << (n ? num(double(*n) / c.nm_experiments) : "inf") << " | " << goal(c.uslc_experiments_to_goal)
        << " / " << goal(c.nm_experiments_to_goal) << " |\n";
    }
    o << "\n";
  }

  o << "## Targets (issue 4, item 8)\n\n| target | measured | status |\n|---|---|---|\n";
  if (const auto* g1 = find_case(r, "g1-paper")) {
    const auto& res = g1->result;
    const double j20 = best_cost_within(res, 20);
    o << "| G1 from (90, 3, 1): J <= 10 % of the initial within 20 cycles | " << num(100.0 * j20 / res.initial_cost)
      << " % (" << num(j20) << " / " << num(res.initial_cost) << "); " << num(100.0 * res.best_cost / res.initial_cost)
      << " % after " << res.experiments << " | " << status(j20 <= 0.1 * res.initial_cost) << " |\n";
    o << "| G1: standard overshoot <= 2 % | " << num(res.best.standard.overshoot) << " % | "
      << status(res.best.standard.overshoot <= 2.0) << " |\n";
  } else {
    o << "| G1 targets | g1-paper not run | not measured |\n";
  }
  for (const char* name : {"g2a", "g2b"}) {
    if (const auto* c = find_case(r, name)) {
      const double os = c->result.best.standard.overshoot;
      o << "| " << name << ": the paper's ~2 % overshoot (read as <= 2 %) | " << num(os) << " % | " << status(os <= 2.0)
        << " |\n";
    }
  }
  if (!r.sweeps.empty()) {
    for (const auto& s : r.sweeps)
      o << "| " << s.name << ": >= 95 % of " << s.seeds << " seeds succeed | " << s.converged << " of " << s.seeds << " ("
        << format("%.0f", 100.0 * s.converged / s.seeds) << " %) | " << status(s.converged >= 0.95 * s.seeds) << " |\n";
  } else {
    o << "| >= 95 % of 20 seeds of the biased cases succeed | not run | not measured |\n";
  }
  if (r.nelder_mead_error.empty() && !r.nelder_mead.empty()) {
    const double ratio = *median_experiment_ratio(r.nelder_mead);
    o << "| at median over the cases, USLC reaches Nelder-Mead's 100-experiment J in <= 1/3 of the experiments | "
      << "median ratio " << (std::isfinite(ratio) ? num(ratio) : "inf") << " over " << r.nelder_mead.size()
      << " cases | " << status(ratio <= 1.0 / 3.0) << " |\n";
  } else {
    o << "| USLC reaches Nelder-Mead's 100-experiment J in <= 1/3 of the experiments | "
      << (r.nelder_mead_error.empty() ? "not run" : r.nelder_mead_error) << " | not measured |\n";
  }
  if (r.g1_tune_seconds) {
    o << "| a full 100-cycle simulated tune of G1 takes < 1 s | " << format("%.0f ms", *r.g1_tune_seconds * 1e3)
      << " for " << r.g1_tune_cycles << " cycles (median of 3 in-process runs of g1-paper, no report)"
      << (r.g1_tune_cycles < 100 ? "; it stopped before 100 cycles" : "") << " | "
      << status(*r.g1_tune_seconds < 1.0) << " |\n";
  } else {
    o << "| a full 100-cycle simulated tune of G1 takes < 1 s | g1-paper not run | not measured |\n";
  }
  o << "\nThe speed figure is a measurement of this run on the machine above (see also docs/BENCHMARKS.md), "
       "not a test.\n";
  return o.str();
}

nlohmann::json reproduction_json(const Reproduction& r) {
  nlohmann::json cases = nlohmann::json::array();
  for (const auto& c : r.cases) {
    const auto& res = c.result;
    nlohmann::json j = {{"name", c.name},
                        {"case_file", c.case_file},
                        {"converged", res.converged},
                        {"stop_reason", stop_text(res)},
                        {"cycles", res.cycles},
                        {"experiments", res.experiments},
                        {"initial_cost", res.initial_cost},
                        {"best_cost", res.best_cost},
                        {"best_cost_within_20", best_cost_within(res, 20)},
                        {"best_gains", to_json(res.best_gains)},
                        {"best_indicators", to_json(res.best)},
                        {"max_overshoot_during_learning", res.max_overshoot_during_learning},
                        {"wall_seconds", c.wall_seconds},
                        {"report_dir", c.report_dir}};
    if (const auto p = paper_report(c.name)) {
      nlohmann::json pj = {{"source", p->source}, {"initial", p->initial}};
      auto put = [&](const char* key, const std::optional<double>& v) { pj[key] = v ? nlohmann::json(*v) : nullptr; };
      put("overshoot", p->overshoot);
      put("rise_time", p->rise_time);
      put("settling_time", p->settling_time);
      put("max_overshoot_during_learning", p->max_overshoot_during_learning);
      pj["cycles"] = p->cycles ? nlohmann::json(*p->cycles) : nullptr;
      j["paper"] = pj;
    }
    cases.push_back(j);
  }
  nlohmann::json sweeps = nlohmann::json::array();
  for (const auto& s : r.sweeps)
    sweeps.push_back({{"name", s.name},
                      {"seeds", s.seeds},
                      {"converged", s.converged},
                      {"failed", s.failed},
                      {"median_best_cost", s.median_best_cost},
                      {"median_overshoot", s.median_overshoot},
                      {"worst_overshoot", s.worst_overshoot},
                      {"overshoot_within_2pct", s.overshoot_within_2pct}});
  nlohmann::json nm = nlohmann::json::array();
  for (const auto& c : r.nelder_mead)
    nm.push_back({{"name", c.name},
                  {"nm_experiments", c.nm_experiments},
                  {"nm_best_cost", c.nm_best_cost},
                  {"uslc_experiments", c.uslc_experiments},
                  {"uslc_best_cost", c.uslc_best_cost},
                  {"nm_stop", c.nm_stop},
                  {"nm_converged", c.nm_converged},
                  {"uslc_stop", c.uslc_stop},
                  {"uslc_converged", c.uslc_converged},
                  {"uslc_experiments_to_nm_cost",
                   c.uslc_experiments_to_nm_cost ? nlohmann::json(*c.uslc_experiments_to_nm_cost) : nullptr}});
  nlohmann::json j = {{"date", r.date}, {"commit", r.commit}, {"cases", cases}, {"seed_sweeps", sweeps},
                      {"nelder_mead", nm}};
  if (!r.nelder_mead_error.empty()) j["nelder_mead_error"] = r.nelder_mead_error;
  if (const auto ratio = median_experiment_ratio(r.nelder_mead); ratio && std::isfinite(*ratio))
    j["nelder_mead_median_ratio"] = *ratio;
  j["g1_tune_seconds"] = r.g1_tune_seconds ? nlohmann::json(*r.g1_tune_seconds) : nullptr;
  j["g1_tune_cycles"] = r.g1_tune_cycles;
  return j;
}

}  // namespace uslc
