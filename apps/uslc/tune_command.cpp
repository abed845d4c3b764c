// uslc tune: learn the PID of a case online, cycle by cycle (Algorithm 1), with reports.

#include <fmt/format.h>

#include <cmath>
#include <iostream>
#include <memory>
#include <sstream>

#include "commands.hpp"
#include "interrupt.hpp"
#include "uslc/io/files.hpp"
#include "uslc/support/shown_input.hpp"
#include "uslc/report/json.hpp"
#include "uslc/report/tuning_report.hpp"
#include "uslc/tuning/case_file.hpp"
#include "uslc/methods/case_runner.hpp"

#include "uslc/tuning/data_files.hpp"

namespace uslc::cli {

std::filesystem::path find_data_file(const std::filesystem::path& path) {
  try {
    return uslc::find_data_file(path);
  } catch (const std::invalid_argument& e) {
    throw UsageError(e.what());
  }
}

namespace {

//! An overshoot in %, or "-" where it is undefined (a diverged response).
std::string shown_percent(double v) {
  return std::isfinite(v) ? fmt::format("{:.3g}%", v) : std::string("n/a (diverged)");
}
std::string optional_percent(double v) {
  return std::isfinite(v) ? fmt::format("{:.3g}%", v) : std::string("-");
}

//! The plant process's transcript in the report folder.
const std::string kTranscript = "plant-transcript.jsonl";

struct TuneOptions {
  std::string case_file;
  std::string method;
  std::optional<std::uint64_t> seed;
  std::string out;
  std::string policy;
  std::optional<std::string> plant_process;  //!< program and arguments, split at whitespace
  double plant_timeout = 60.0;
  bool json = false;
  bool quiet = false;
};

std::string optional_time(const std::optional<double>& t) {
  return t ? fmt::format("{:.4g}", *t) : std::string("-");
}

void print_cycle(const CycleRecord& c) {
  const auto& p = c.evaluation.paper;
  std::cerr << fmt::format(
      "cycle {:3d} {:7s} Kp={:<10.5g} Ki={:<10.5g} Kd={:<10.5g} os={:<9s} tr={:<8s} tt={:<8s} "
      "J={:<10.4g} {:8s} next: {}\n",
      c.cycle, to_string(c.phase), c.gains.kp, c.gains.ki, c.gains.kd,
      optional_percent(c.evaluation.standard.overshoot), optional_time(p.rise_time),
      optional_time(p.settling_time), c.cost,
      c.aborted    ? "aborted"
      : c.diverged ? "diverged"
      : c.unsafe   ? "unsafe"
                   : (c.accepted ? "accepted" : "rejected"),
      c.refiner == Refiner::none
          ? std::string(to_string(c.move))
          : fmt::format("{} ({})", to_string(c.move), to_string(c.refiner)));
  if (c.unsafe && !c.unsafe_reason.empty() && c.unsafe_reason != "diverged")
    std::cerr << fmt::format("          {}: {}\n", c.aborted ? "aborted" : "unsafe", c.unsafe_reason);
  if (c.window_grown)
    std::cerr << fmt::format("          window grown to {:.4g} s: the best had not settled\n", c.window);
}

//! Refuses an --out folder that holds an input of the run: the report replaces it whole.
void refuse_inputs_inside(const std::string& out,
                          const std::vector<std::pair<std::string, std::filesystem::path>>& inputs) {
  for (const auto& [what, path] : inputs)
    if (!path.empty() && inside_folder(path, out))
      throw UsageError("--out " + out + " holds " + what + " " + path.string() +
                       ", and the report replaces the folder whole: choose another --out");
}

//! The peer of --plant-process: split at whitespace, never through a shell; its transcript in
//! the report's temporary folder, written line by line, so a failing peer loses nothing.
ProcessOptions plant_process_options(const TuneOptions& o, const StagedFolder* report) {
  ProcessOptions po;
  std::istringstream words(*o.plant_process);
  for (std::string w; words >> w;) po.argv.push_back(w);
  // An empty value must not fall back to the simulation: the user meant the rig.
  if (po.argv.empty()) throw UsageError("--plant-process: no program given (the value is empty)");
  if (report && po.argv[0].find('/') != std::string::npos)
    refuse_inputs_inside(o.out, {{"the plant program", po.argv[0]}});
  po.timeout = o.plant_timeout;
  po.stop_requested = [] { return interrupt_signal() != 0; };
  if (report) po.log = report->path() / kTranscript;
  return po;
}

ReportOptions report_options(const TuningCase& tc, const CaseRun& run) {
  ReportOptions ro;
  ro.title = tc.name;
  if (run.simulated) ro.model = run.plant;  // a plant process has no model here
  ro.controller = run.controller;
  ro.experiment = run.experiment;
  ro.tuner = run.tuner;
  ro.cost_surface = run.simulated && run.morphing.empty();
  return ro;
}

//! After a failed run through a plant process: --out holds the transcript alone, the record of
//! what ran on the rig, and the error says where it is.
[[noreturn]] void keep_transcript(StagedFolder& report, const std::string& out, const std::exception& e) {
  try {
    report.commit_only({kTranscript});
  } catch (const std::exception& commit_error) {
    throw std::runtime_error(std::string(e.what()) + " (and the transcript was lost: " + commit_error.what() + ")");
  }
  throw std::runtime_error(std::string(e.what()) + " (the plant transcript is in " +
                           (std::filesystem::path(out) / kTranscript).string() + ")");
}

void print_summary(const std::string& name, const TuningResult& result, const std::string& out) {
  const auto& b = result.best_gains;
  std::cout << fmt::format("{}: {} after {} cycles ({} experiments), stop: {}\n", name,
                           result.converged ? "converged" : "not converged", result.cycles,
                           result.experiments, stop_text(result));
  std::cout << fmt::format("  initial  Kp={:.6g} Ki={:.6g} Kd={:.6g}  J={:.4g}  overshoot={}\n",
                           result.initial_gains.kp, result.initial_gains.ki, result.initial_gains.kd,
                           result.initial_cost, shown_percent(result.initial.standard.overshoot));
  std::cout << fmt::format("  learned  Kp={:.6g} Ki={:.6g} Kd={:.6g}  J={:.4g}  overshoot={}\n",
                           b.kp, b.ki, b.kd, result.best_cost, shown_percent(result.best.standard.overshoot));
  std::cout << fmt::format("  max overshoot while learning {}; unsafe experiments {} ({} aborted)\n",
                           shown_percent(result.max_overshoot_during_learning),
                           result.unsafe_experiments, result.aborted_experiments);
  const Verification& v = result.verification;
  const StandardStepInfo& s = v.evaluation.standard;
  if (v.ran)
    std::cout << fmt::format(
        "  {} on {:.4g} s: overshoot={} rise={:.4g} s settling (2 %)={:.4g} s peak |u|={:.4g}{}{}\n",
        v.verified ? "verified" : "NOT verified", v.window, shown_percent(s.overshoot),
        s.rise_time, s.settling_time, v.peak_abs_u, v.target_met ? ", target met" : ", target not met",
        v.reason.empty() ? "" : " (" + v.reason + ")");
  if (!out.empty()) std::cout << "  report: " << out << "/index.html\n";
}

int run_tune(const TuneOptions& o) {
  install_interrupt_handlers();
  const std::filesystem::path case_path = find_data_file(o.case_file);
  const TuningCase tc = load_case(case_path);
  RunCaseOptions ro_case;
  ro_case.seed = o.seed;
  if (!o.method.empty()) {
    ro_case.method = learning_method_named(o.method);
    if (!ro_case.method)
      throw UsageError("--method: unknown method '" + shown_input(o.method) + "'");
  }
  if (ro_case.method.value_or(tc.learning.method) == LearningMethod::uslc)
    ro_case.policy_path =
        find_data_file(o.policy.empty() ? tc.learning.policy : std::filesystem::path(o.policy));
  // The report folder is checked and its temporary sibling made before the first experiment
  // (on a rig, experiments cost); it replaces --out whole at the end, or is removed.
  std::optional<StagedFolder> report;
  if (!o.out.empty()) {
    refuse_inputs_inside(o.out, {{"the case file", case_path}, {"the policy", ro_case.policy_path}});
    // An earlier report, or the transcript a failed plant run left.
    report.emplace(o.out, "--out", std::vector<std::string>{"report.json", kTranscript});
  }
  ro_case.on_cycle = [quiet = o.quiet](const CycleRecord& c) {
    if (!quiet) print_cycle(c);
    throw_if_interrupted();
  };
  if (!o.quiet)
    ro_case.on_plant_change = [](const Plant& p) { std::cerr << "plant changed: " << p.describe() << "\n"; };
  if (o.plant_process) ro_case.plant_process = plant_process_options(o, report ? &*report : nullptr);
  std::optional<CaseRun> run;
  try {
    run.emplace(run_case(tc, ro_case));
    if (report) {
      write_tuning_report_files(report->path(), run->result, report_options(tc, *run));
      throw_if_interrupted();
      report->commit();
    }
  } catch (const std::exception& e) {
    if (report && ro_case.plant_process && std::filesystem::exists(report->path() / kTranscript))
      keep_transcript(*report, o.out, e);
    throw;
  }
  if (o.json) std::cout << tuning_json(run->result).dump(2) << "\n";
  else print_summary(tc.name, run->result, o.out);
  // 0: verified and the threshold or target met (a rule: verified); 3: ended without.
  return accomplished(run->result) ? 0 : 3;
}

}  // namespace

Action add_tune_command(CLI::App& app) {
  auto opt = std::make_shared<TuneOptions>();
  CLI::App* cmd = app.add_subcommand("tune", "Learn the PID of a case online (Algorithm 1)");
  cmd->add_option("case", opt->case_file, "Case file (TOML), e.g. cases/g1-paper.toml")->required();
  cmd->add_option("--method", opt->method, "uslc | nelder-mead | bobyqa | random | ziegler-nichols | simc | amigo | mrac");
  cmd->add_option("--seed", opt->seed, "Seed of the plant's uncertainty and the noise")
      ->check(whole_at_least(0));
  cmd->add_option("--out", opt->out, "Write cycles.csv, responses.csv, report.json, figures and index.html here");
  cmd->add_option("--policy", opt->policy, "Policy model file (default: the case's, models/uslc-policy.json)");
  cmd->add_option("--plant-process", opt->plant_process,
                  "Run the experiments in this program (JSON lines, docs/PROTOCOL.md) instead of "
                  "simulating the case's plant; arguments separated by spaces");
  cmd->add_option("--plant-timeout", opt->plant_timeout,
                  "Longest wait for the plant process to answer one experiment [s]")
      ->check(above(0.0));
  cmd->add_flag("--json", opt->json, "Print the result as one JSON object");
  cmd->add_flag("--quiet", opt->quiet, "No line per cycle on stderr");
  return [opt] { return run_tune(*opt); };
}

}  // namespace uslc::cli
