// uslc tune: learn the PID of a case online, cycle by cycle (Algorithm 1), with reports.

#include <fmt/format.h>

#include <cmath>
#include <iostream>
#include <memory>
#include <sstream>

#include "commands.hpp"
#include "interrupt.hpp"
#include "tune_parts.hpp"
#include "uslc/io/files.hpp"
#include "uslc/support/shown_input.hpp"
#include "uslc/report/json.hpp"
#include "uslc/report/run_summary.hpp"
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
std::string percent4(double v) {
  return std::isfinite(v) ? fmt::format("{:.4g}%", v) : std::string("n/a (diverged)");
}
std::string optional_percent(double v) {
  return std::isfinite(v) ? fmt::format("{:.3g}%", v) : std::string("-");
}

//! The plant process's transcript in the report folder.
const std::string kTranscript = "plant-transcript.jsonl";
//! The open-loop probe of a plant process run with no case file: its own peer session.
const std::string kProbeTranscript = "probe-transcript.jsonl";
const std::string kDerivedCase = "case.toml";

struct TuneOptions {
  std::string case_file;  //!< "-": read from stdin
  std::optional<std::string> plant;  //!< --plant TF: the case derived from the plant
  PlantFlags plant_flags;            //!< the other --plant flags (transfer_function unused)
  bool print_case = false;
  std::string method;
  std::optional<std::uint64_t> seed;
  std::optional<double> noise;  //!< measurement noise std, a fraction of |amplitude|
  std::optional<std::uint64_t> noise_seed;  //!< the noise's alone (--seed also redraws the plant)
  SensorFlags sensor;  //!< coloured noise, drift, resolution
  std::string out;
  std::string policy;
  std::optional<std::string> plant_process;  //!< program and arguments, split at whitespace
  double plant_timeout = 60.0;
  std::string resume;  //!< the folder of an interrupted run through a plant process
  bool json = false;
  bool quiet = false;
};

std::string optional_time(const std::optional<double>& t) {
  return t ? fmt::format("{:.4g}", *t) : std::string("-");
}

//! One line per cycle; a resumed run's cycle served from the record says "replayed".
void print_cycle(const CycleRecord& c, bool replayed = false) {
  const auto& p = c.evaluation.paper;
  std::cerr << fmt::format(
      "cycle {:3d} {:7s} Kp={:<10.5g} Ki={:<10.5g} Kd={:<10.5g} os={:<9s} tr={:<8s} tt={:<8s} "
      "J={:<10.4g} {:8s} next: {}{}\n",
      c.cycle, to_string(c.phase), c.gains.kp, c.gains.ki, c.gains.kd,
      optional_percent(c.evaluation.standard.overshoot), optional_time(p.rise_time),
      optional_time(p.settling_time), c.cost,
      c.aborted    ? "aborted"
      : c.diverged ? "diverged"
      : c.unsafe   ? "unsafe"
                   : (c.accepted ? "accepted" : "rejected"),
      c.refiner == Refiner::none
          ? std::string(to_string(c.move))
          : fmt::format("{} ({})", to_string(c.move), to_string(c.refiner)),
      replayed ? "  replayed from the record" : "");
  if (c.unsafe && !c.unsafe_reason.empty() && c.unsafe_reason != "diverged")
    std::cerr << fmt::format("          {}: {}\n", c.aborted ? "aborted" : "unsafe", c.unsafe_reason);
  if (c.window_grown)
    std::cerr << fmt::format("          window grown to {:.4g} s: the best had not settled\n", c.window);
  if (!c.filtered.passed)  // the safety filter on the next candidate
    std::cerr << fmt::format("          filtered: {}{}{}\n", c.filtered.text(),
                             c.filter_refusals > 0 ? fmt::format(" ({} proposals refused)", c.filter_refusals) : "",
                             c.filter_adjustment.empty() ? "" : "; next: " + c.filter_adjustment);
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
  po.warn = [](const std::string& warning) { std::cerr << "warning: " << warning << "\n"; };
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
  ro.replayed_cycles = run.replayed_cycles;
  return ro;
}

//! After a failed run through a plant process: --out holds the transcript alone, the record of
//! what ran on the rig, and the error says where it is.
[[noreturn]] void keep_transcript(StagedFolder& report, const std::string& out, const std::exception& e) {
  std::string where;
  for (const auto& [name, what] : {std::pair{kTranscript, "the plant transcript"},
                                   std::pair{kProbeTranscript, "the probe's transcript"}})
    if (std::filesystem::exists(report.path() / name))
      where += (where.empty() ? "" : ", ") + std::string(what) + " is in " +
               (std::filesystem::path(out) / name).string();
  try {
    report.commit_only({kTranscript, kProbeTranscript, kDerivedCase});
  } catch (const std::exception& commit_error) {
    throw std::runtime_error(std::string(e.what()) + " (and the transcript was lost: " + commit_error.what() + ")");
  }
  throw std::runtime_error(std::string(e.what()) + " (" + where + ")");
}

//! Ms from the verified response and the margins on the model identified from it.
std::string verified_robustness(const Verification& v) {
  const auto g4 = [](double x) { return std::isnan(x) ? std::string("-") : fmt::format("{:.4g}", x); };
  const std::optional<SensitivityEstimate>& ms = v.evaluation.sensitivity;
  std::string out = "Ms from the verified response " +
                    (ms ? g4(ms->peak) + (ms->reliable ? "" : " (" + std::string(to_string(ms->issue)) + ")")
                        : std::string("-"));
  if (!v.margins) return out + "; no identified model (" + v.margins_why_none + ")";
  const LoopMargins& m = *v.margins;
  if (!m.stable) return out + "; on the identified model the closed loop is UNSTABLE";
  return out + fmt::format("; on the identified model GM={} PM={} deg Ms={}", g4(m.gain_margin),
                           g4(m.phase_margin), g4(m.ms));
}

void print_summary(const std::string& name, const TuningResult& result) {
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
  if (v.ran && v.experiments == 0) {  // refused before it ran (the safety filter's model)
    std::cout << "  NOT verified: " << v.reason << "\n";
    return;
  }
  if (v.ran)
    std::cout << fmt::format(
        "  {} on {:.4g} s: overshoot={} rise={:.4g} s settling (2 %)={:.4g} s peak |u|={:.4g}{}{}\n",
        v.verified ? "verified" : "NOT verified", v.window, percent4(s.overshoot),
        s.rise_time, s.settling_time, v.peak_abs_u, v.target_met ? ", target met" : ", target not met",
        v.reason.empty() ? "" : " (" + v.reason + ")");
  if (v.ran) std::cout << "  " << verified_robustness(v) << "\n";
}

//! The case to tune, whichever way it was given, and where it came from.
struct LoadedCase {
  TuningCase tuning_case;
  std::filesystem::path path;          //!< the case file; empty for stdin and --plant
  std::optional<PlantCase> plant_case;  //!< --plant: the probe and the derived TOML
};

//! --plant-process with no case file: the case comes from probing the process.
bool probes_process(const TuneOptions& o) { return o.plant_process && o.case_file.empty() && !o.plant; }

//! A case file is a few hundred bytes; stdin is read up to this and no further.
constexpr std::size_t kMaxStdinCase = 1 << 20;

TuningCase case_from_stdin() {
  std::string text;
  char buffer[1 << 14];
  while (std::cin.read(buffer, sizeof buffer) || std::cin.gcount() > 0) {
    text.append(buffer, static_cast<std::size_t>(std::cin.gcount()));
    if (text.size() > kMaxStdinCase)
      throw UsageError("<stdin>: the case is longer than 1 MiB (a case file is a few hundred bytes)");
  }
  if (std::cin.bad()) throw UsageError("<stdin>: cannot read the case");
  return parse_case(text, "<stdin>");
}

//! The --plant flags a case file must not be given with (it states its own), by name.
std::vector<std::string> plant_flags_given(const TuneOptions& o) {
  const PlantFlags& f = o.plant_flags;
  std::vector<std::string> given;
  const std::vector<std::pair<const char*, bool>> flags = {
      {"--spec", f.spec.has_value()},           {"--max-overshoot", f.max_overshoot_percent.has_value()},
      {"--max-sensitivity", f.max_sensitivity.has_value()}, {"--u-min", f.u_min.has_value()},
      {"--u-max", f.u_max.has_value()},         {"--amplitude", f.amplitude.has_value()},
      {"--y-min", f.y_min.has_value()},         {"--y-max", f.y_max.has_value()},
      {"--mode", f.mode.has_value()},           {"--ts", f.ts.has_value()},
      {"--print-case", o.print_case}};
  for (const auto& [name, set] : flags)
    if (set) given.push_back(name);
  return given;
}

void check_case_source(const TuneOptions& o) {
  if (o.plant && !o.case_file.empty())
    throw UsageError("--plant derives the case from the plant: give a case file or --plant, not both");
  if (o.plant && o.plant_process)
    throw UsageError("--plant simulates its transfer function and --plant-process runs a program: give one");
  if (probes_process(o) && !o.resume.empty())
    throw UsageError("--resume needs the interrupted run's case: its folder's case.toml (uslc tune "
                     "DIR/case.toml --plant-process ... --resume DIR)");
  if (o.plant || probes_process(o)) return;
  if (o.case_file.empty())
    throw UsageError("give a case file (CASE, or - to read it from stdin), --plant TF or --plant-process CMD");
  const std::vector<std::string> given = plant_flags_given(o);
  if (!given.empty())
    throw UsageError(given.front() + " needs --plant or --plant-process without a case file (a case "
                                     "file states its own targets, limits and experiment)");
}

//! The probe's peer log goes to the staged report, line by line (kept if anything fails).
LoadedCase load_tuning_case(const TuneOptions& o, const StagedFolder* report) {
  check_case_source(o);
  if (o.plant || probes_process(o)) {
    PlantFlags f = o.plant_flags;
    std::optional<PlantCase> pc;
    if (o.plant) {
      f.transfer_function = *o.plant;
      pc = derive_plant_case(f);
    } else {
      ProcessOptions peer = plant_process_options(o, nullptr);
      if (report) peer.log = report->path() / kProbeTranscript;
      pc = derive_process_case(f, std::move(peer));
    }
    TuningCase tc = pc->tuning_case;
    return {std::move(tc), {}, std::move(*pc)};
  }
  if (o.case_file == "-") return {case_from_stdin(), {}, std::nullopt};
  const std::filesystem::path path = find_data_file(o.case_file);
  return {load_case(path), path, std::nullopt};
}

void print_result(const LoadedCase& loaded, const CaseRun& run, const TuneOptions& o) {
  const SummaryMargins margins = summary_margins(run);
  const std::optional<OpenLoopProbe> probe =
      loaded.plant_case ? std::optional<OpenLoopProbe>(loaded.plant_case->probe) : std::nullopt;
  const std::optional<ProbedCase> probed =
      probe ? std::optional<ProbedCase>(ProbedCase{*probe, run.tuning_case.learning}) : std::nullopt;
  if (o.json) {
    std::cout << run_json(run.result, margins, probed ? &*probed : nullptr, run.replayed_cycles).dump(2)
              << "\n";
    return;
  }
  print_summary(loaded.tuning_case.name, run.result);
  print_engineer_summary(run, margins);
  if (probe) std::cout << spec_line(check_spec(run.result, margins, run.tuning_case.learning)) << "\n";
  if (probe) std::cout << probe_line(*probe, run.result.experiments) << "\n";
  if (!o.out.empty()) std::cout << "  report: " << o.out << "/index.html\n";
}

//! The report folder, checked and its temporary sibling made before the first experiment (on a
//! rig, experiments cost); it replaces --out whole at the end, or is removed.
void stage_report(std::optional<StagedFolder>& report, const TuneOptions& o,
                  const std::filesystem::path& case_path, const std::filesystem::path& policy_path) {
  if (o.out.empty() || report) return;
  refuse_inputs_inside(o.out, {{"the case file", case_path}, {"the policy", policy_path}});
  // An earlier report, or the transcripts a failed plant run left.
  report.emplace(o.out, "--out", std::vector<std::string>{"report.json", kTranscript, kProbeTranscript});
}

std::optional<LearningMethod> method_of(const TuneOptions& o) {
  if (o.method.empty()) return std::nullopt;
  const std::optional<LearningMethod> m = learning_method_named(o.method);
  if (!m) throw UsageError("--method: unknown method '" + shown_input(o.method) + "'");
  return m;
}

//! The policy file the run reads (uslc only; empty for a baseline).
std::filesystem::path policy_of(const TuneOptions& o, const TuningCase& tc) {
  if (method_of(o).value_or(tc.learning.method) != LearningMethod::uslc) return {};
  return find_data_file(o.policy.empty() ? tc.learning.policy : std::filesystem::path(o.policy));
}

//! The case; a process probed for it gets its report folder first (the probe runs on the rig),
//! and the probe's transcript is kept if anything fails.
LoadedCase load_staged_case(const TuneOptions& o, std::optional<StagedFolder>& report) {
  if (probes_process(o) && !o.print_case) stage_report(report, o, {}, policy_of(o, TuningCase{}));
  try {
    return load_tuning_case(o, report ? &*report : nullptr);
  } catch (const std::exception& e) {
    if (report && std::filesystem::exists(report->path() / kProbeTranscript)) keep_transcript(*report, o.out, e);
    throw;
  }
}

//! The run's options from the flags: method, policy, peer, resume, the per-cycle lines.
RunCaseOptions run_options(const TuneOptions& o, const TuningCase& tc, const StagedFolder* report) {
  RunCaseOptions ro;
  ro.seed = o.seed;
  ro.noise_seed = o.noise_seed;
  ro.method = method_of(o);
  ro.policy_path = policy_of(o, tc);
  ro.on_cycle = [quiet = o.quiet](const CycleRecord& c) {
    if (!quiet) print_cycle(c);
    throw_if_interrupted();
  };
  if (!o.quiet)
    ro.on_plant_change = [](const Plant& p) { std::cerr << "plant changed: " << p.describe() << "\n"; };
  if (o.plant_process) ro.plant_process = plant_process_options(o, report);
  // The old transcript is read whole before the run, so --out may be the folder it is in.
  if (!o.resume.empty()) {
    if (!o.plant_process) throw UsageError("--resume needs --plant-process (a simulated run repeats exactly: run it again)");
    ro.resume = std::filesystem::path(o.resume) / kTranscript;
    ro.on_resumed_cycle = [quiet = o.quiet](const CycleRecord& c, bool replayed) {
      if (!quiet) print_cycle(c, replayed);
      throw_if_interrupted();
    };
  }
  return ro;
}

int run_tune(const TuneOptions& o) {
  install_interrupt_handlers();
  std::optional<StagedFolder> report;
  const LoadedCase loaded = load_staged_case(o, report);
  if (o.print_case) {
    std::cout << loaded.plant_case->toml;
    return 0;
  }
  TuningCase tc = loaded.tuning_case;
  if (o.noise) tc.experiment.noise_std = *o.noise * std::abs(tc.experiment.amplitude);
  apply_sensor_flags(tc.experiment, o.sensor);
  // The report folder is checked and staged before the first experiment of the run.
  stage_report(report, o, loaded.path, policy_of(o, tc));
  // The derived case beside its report from the start, kept with the transcripts on failure:
  // what --resume needs.
  if (report && loaded.plant_case) write_file_atomically(report->path() / kDerivedCase, loaded.plant_case->toml);
  const RunCaseOptions ro_case = run_options(o, tc, report ? &*report : nullptr);
  std::optional<CaseRun> run;
  try {
    run.emplace(run_case(tc, ro_case));
    if (report) {
      write_tuning_report_files(report->path(), run->result, report_options(tc, *run));
      throw_if_interrupted();
      report->commit();
    }
  } catch (const std::exception& e) {
    if (report && ro_case.plant_process &&
        (std::filesystem::exists(report->path() / kTranscript) ||
         std::filesystem::exists(report->path() / kProbeTranscript)))
      keep_transcript(*report, o.out, e);
    throw;
  }
  print_result(loaded, *run, o);
  // 0: verified and the threshold or target met (a rule: verified); 3: ended without.
  return accomplished(run->result) ? 0 : 3;
}

}  // namespace

//! The options of a case derived from the plant (docs/CASES.md, "A plant without a case file").
void add_plant_options(CLI::App& cmd, TuneOptions& o) {
  PlantFlags& f = o.plant_flags;
  cmd.add_option("--plant", o.plant,
                 "Tune this transfer function with no case file, e.g. \"exp(-2*s)/(10*s+1)\": a "
                 "first open-loop step finds its gain and time scale T, and the case follows "
                 "(window 15 T, sluggish initial gains, targets relative to T)");
  cmd.add_option("--spec", f.spec,
                 "With --plant: robust (Ms <= 1.4, overshoot <= 2 %), balanced (1.6, 5 %; the "
                 "default) or fast (2.0, 10 %)");
  cmd.add_option("--max-overshoot", f.max_overshoot_percent,
                 "With --plant: the overshoot target [%] (default: the spec's); learning's safety "
                 "bound stays max(initial, 30 %)")
      ->check(in_range(0.0, 100.0));
  cmd.add_option("--max-sensitivity", f.max_sensitivity,
                 "With --plant: the Ms limit, the case key max_sensitivity (default: the spec's)")
      ->check(above(1.0));
  cmd.add_option("--u-min", f.u_min, "With --plant: the controller output's lower limit (default: none)");
  cmd.add_option("--u-max", f.u_max, "With --plant: its upper limit (default: none)");
  cmd.add_option("--y-min", f.y_min,
                 "With --plant: the output's lower bound (below 0, the plant at rest): the probe "
                 "stops there, and learning's [safety] y_min (default: none)");
  cmd.add_option("--y-max", f.y_max,
                 "With --plant: its upper bound (above the setpoint; [safety] y_max; default: none)");
  cmd.add_option("--amplitude", f.amplitude,
                 "With --plant: the setpoint step and the open-loop probe's input step (default 1)")
      ->check(above(0.0));
  cmd.add_option("--mode", f.mode, "With --plant: continuous (the default) or discrete PID")
      ->check(CLI::IsMember({"continuous", "discrete"}));
  cmd.add_option("--ts", f.ts,
                 "With --plant --mode discrete: the controller's sample time [s] (default T/100)")
      ->check(above(0.0));
  cmd.add_flag("--print-case", o.print_case,
               "With --plant (or --plant-process without a case): print the derived case as TOML (to save and edit) and exit 0 without tuning");
}

Action add_tune_command(CLI::App& app) {
  auto opt = std::make_shared<TuneOptions>();
  CLI::App* cmd = app.add_subcommand("tune", "Learn the PID of a case online (Algorithm 1)");
  cmd->add_option("case", opt->case_file,
                  "Case file (TOML), e.g. cases/g1-paper.toml; - reads it from stdin (at most 1 MiB)");
  add_plant_options(*cmd, *opt);
  cmd->add_option("--method", opt->method, "uslc | nelder-mead | bobyqa | random | ziegler-nichols | simc | amigo | mrac");
  cmd->add_option("--seed", opt->seed, "Seed of the plant's uncertainty and the noise")
      ->check(whole_at_least(0));
  cmd->add_option("--noise", opt->noise,
                  "Measurement noise in every experiment: Gaussian, std this fraction of the step "
                  "(0.01: 1 %), in place of the case's noise_std; --noise-seed or --seed seeds it")
      ->check(at_least(0.0));
  cmd->add_option("--noise-seed", opt->noise_seed,
                  "Seed of the noise alone, in place of the case's noise_seed (--seed also redraws "
                  "the plant's uncertainty)")
      ->check(whole_at_least(0));
  add_sensor_options(*cmd, opt->sensor);
  cmd->add_option("--out", opt->out, "Write cycles.csv, responses.csv, report.json, figures and index.html here");
  cmd->add_option("--policy", opt->policy, "Policy model file (default: the case's, models/uslc-policy.json)");
  cmd->add_option("--plant-process", opt->plant_process,
                  "Run the experiments in this program (JSON lines, docs/PROTOCOL.md) instead of "
                  "simulating the case's plant; arguments separated by spaces. Without a case "
                  "file, its case is derived as --plant's, from open-loop steps run in it (the "
                  "--plant flags apply)");
  cmd->add_option("--plant-timeout", opt->plant_timeout,
                  "Longest wait for the plant process to answer one experiment [s]")
      ->check(above(0.0));
  cmd->add_option("--resume", opt->resume,
                  "With --plant-process: continue the run whose folder (its --out) holds this "
                  "case's plant-transcript.jsonl; no recorded experiment runs again");
  cmd->add_flag("--json", opt->json, "Print the result as one JSON object");
  cmd->add_flag("--quiet", opt->quiet, "No line per cycle on stderr");
  return [opt] { return run_tune(*opt); };
}

}  // namespace uslc::cli
