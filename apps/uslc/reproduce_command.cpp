// uslc reproduce: tunes every paper case and writes docs/REPRODUCTION.md (the paper's Section 5
// beside uslc's numbers, with the figures, and the targets met or missed).

#include <fmt/format.h>
#include <sys/utsname.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <ctime>
#include <fstream>
#include <iostream>
#include <memory>
#include <mutex>

#include "commands.hpp"
#include "interrupt.hpp"
#include "uslc/io/files.hpp"
#include "uslc/io/process.hpp"
#include "uslc/experiment/batch.hpp"
#include "uslc/report/files.hpp"
#include "uslc/report/reproduction.hpp"
#include "uslc/report/tuning_report.hpp"
#include "uslc/support/shown_input.hpp"
#include "uslc/tuning/case_file.hpp"
#include "uslc/methods/case_runner.hpp"

#ifndef USLC_SOURCE_DIR
#define USLC_SOURCE_DIR "."
#endif

namespace uslc::cli {
namespace {

const std::vector<std::string> kPaperCases = {"g1-paper", "g1-90-10-10", "g1-10-1-1", "g2a",
                                              "g2b",      "morphing",    "pendulum"};
//! The cases with the paper's 20 % random model bias, swept over seeds.
const std::vector<std::string> kBiasedCases = {"g2a", "g2b"};

struct ReproduceOptions {
  std::string out = std::string(USLC_SOURCE_DIR) + "/docs";
  std::string cases;
  int seeds = 20;
  int threads = 2;
  std::string policy;
  bool keep_samples = false;
  bool surface = false;
  bool quiet = false;
};

//! What `git -C <source> ARGS...` prints (started without a shell), or "" if it fails.
std::string git_output(std::vector<std::string> args) {
  args.insert(args.begin(), {"git", "-C", USLC_SOURCE_DIR});
  ProgramRun run;
  run.argv = std::move(args);
  run.stderr_to = ProgramOutput::discard;
  run.timeout = 60.0;
  try {
    const ProgramResult r = run_program(run);
    if (!r.succeeded()) return {};
    std::string text = r.out;
    while (!text.empty() && (text.back() == '\n' || text.back() == ' ')) text.pop_back();
    return text;
  } catch (const std::runtime_error&) {
    return {};  // no git
  }
}

std::string machine() {
  std::string cpu = "unknown CPU";
  std::ifstream in("/proc/cpuinfo");
  for (std::string line; std::getline(in, line);)
    if (line.rfind("model name", 0) == 0) {
      cpu = line.substr(line.find(':') + 2);
      break;
    }
  utsname u{};
  ::uname(&u);
  return fmt::format("{}, {} cores, {} {}", cpu, ::sysconf(_SC_NPROCESSORS_ONLN), u.sysname, u.release);
}

//! Keeps at most about max_points samples of each response (a stride, plus each response's
//! peak and last sample) so the SVG figures stay small enough for docs/; the numbers of the doc
//! come from the full responses.
void thin_for_figures(TuningResult& result, std::size_t max_points) {
  for (StepResponse& r : result.responses) {
    const std::size_t n = r.y.size();
    if (n <= max_points) continue;
    const std::size_t stride = (n + max_points - 1) / max_points;
    const std::size_t peak = std::max_element(r.y.begin(), r.y.end()) - r.y.begin();
    std::size_t kept = 0;
    for (std::size_t i = 0; i < n; ++i) {
      if (i % stride != 0 && i != peak && i != n - 1) continue;
      for (auto* v : {&r.t, &r.r, &r.y, &r.u, &r.e})
        if (v->size() == n) (*v)[kept] = (*v)[i];
      ++kept;
    }
    for (auto* v : {&r.t, &r.r, &r.y, &r.u, &r.e})
      if (v->size() == n) v->resize(kept);
  }
}

double seconds_since(std::chrono::steady_clock::time_point start) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
}

int run_reproduce(const ReproduceOptions& o) {
  install_interrupt_handlers();
  namespace fs = std::filesystem;
  std::vector<std::string> names = kPaperCases;
  if (!o.cases.empty()) {
    names.clear();
    for (std::size_t start = 0; start <= o.cases.size();) {
      const std::size_t comma = std::min(o.cases.find(',', start), o.cases.size());
      const std::string name = o.cases.substr(start, comma - start);
      if (std::find(kPaperCases.begin(), kPaperCases.end(), name) == kPaperCases.end())
        throw UsageError("--cases: unknown case '" + shown_input(name) +
                         "' (g1-paper, g1-90-10-10, g1-10-1-1, g2a, g2b, morphing, pendulum)");
      names.push_back(name);
      start = comma + 1;
    }
  }
  if (o.seeds < 0) throw UsageError("--seeds must be >= 0");
  if (o.threads < 1) throw UsageError("--threads must be >= 1");
  auto progress = [&](const std::string& line) {
    if (!o.quiet) std::cerr << "reproduce: " << line << "\n";
  };

  Reproduction rep;
  rep.command = "uslc reproduce" + (o.cases.empty() ? std::string() : " --cases " + o.cases) +
                (o.seeds == 20 ? std::string() : fmt::format(" --seeds {}", o.seeds)) +
                (o.keep_samples ? " --keep-samples" : "") + (o.surface ? " --surface" : "");
  rep.filtered = names.size() != kPaperCases.size();
  {
    std::ifstream load("/proc/loadavg");
    load >> rep.load_average;
  }
  rep.cpus = static_cast<int>(::sysconf(_SC_NPROCESSORS_ONLN));
  rep.machine = machine();
  const std::string commit = git_output({"rev-parse", "--short", "HEAD"});
  rep.commit = commit.empty() ? "unknown" : commit;
  // The binary may hold work not committed yet: say so, the numbers are not the commit's then.
  if (!commit.empty() &&
      !git_output({"status", "--porcelain", "--", "src", "include", "apps", "models", "cases"}).empty())
    rep.commit += " (with uncommitted changes in src, include, apps, models or cases)";
  const std::time_t now = std::time(nullptr);
  char date[32];
  std::strftime(date, sizeof date, "%Y-%m-%d %H:%M UTC", std::gmtime(&now));
  rep.date = date;

  // Every output is checked before the first experiment; each case's report is built in a
  // temporary folder, and all of them replace the earlier ones together at the end.
  const fs::path out(o.out);
  const fs::path figures = out / "reproduction";
  std::error_code ec;
  // Folders this run creates are removed again if it fails (rmdir: only while empty).
  std::vector<fs::path> created;
  for (const fs::path& p : {out, figures})
    if (!fs::exists(p)) created.insert(created.begin(), p);
  struct RemoveIfEmpty {
    const std::vector<fs::path>& folders;
    bool keep = false;
    ~RemoveIfEmpty() {
      std::error_code ignored;
      for (const fs::path& p : folders)
        if (!keep) fs::remove(p, ignored);
    }
  } cleanup{created};
  fs::create_directories(figures, ec);
  if (ec) throw UsageError("--out " + o.out + ": cannot create " + figures.string() + ": " + ec.message());
  check_output_file(out / "REPRODUCTION.md", "--out");
  check_output_file(figures / "reproduction.json", "--out");
  std::vector<StagedFolder> reports;
  for (const auto& name : names) reports.emplace_back(figures / name, "--out", std::vector<std::string>{"report.json"});

  std::vector<TuningCase> cases;
  for (const auto& name : names) cases.push_back(load_case(find_data_file("cases/" + name + ".toml")));
  auto options_for = [&](const TuningCase& tc) {
    RunCaseOptions ro;
    ro.on_cycle = [](const CycleRecord&) { throw_if_interrupted(); };
    ro.policy_path = find_data_file(o.policy.empty() ? tc.learning.policy : fs::path(o.policy));
    return ro;
  };

  std::vector<TuningResult> uslc_results;
  for (std::size_t i = 0; i < cases.size(); ++i) {
    const TuningCase& tc = cases[i];
    progress(tc.name);
    const RunCaseOptions ro = options_for(tc);
    const auto start = std::chrono::steady_clock::now();
    CaseRun run = run_case(tc, ro);
    ReproducedCase rc;
    rc.wall_seconds = seconds_since(start);
    rc.name = tc.name;
    rc.description = tc.description;
    rc.case_file = "cases/" + tc.name + ".toml";
    rc.threshold = run.tuner.threshold;
    rc.report_dir = "reproduction/" + names[i];
    ReportOptions report;
    report.title = tc.name;
    report.model = run.plant;
    report.controller = run.controller;
    report.experiment = run.experiment;
    report.tuner = run.tuner;
    report.cost_surface = o.surface && run.morphing.empty();
    rc.surface = report.cost_surface;
    // The case's report replaces the previous one whole (no stale files of an older run).
    const fs::path fresh = reports[i].path();
    if (o.keep_samples) {
      write_tuning_report_files(fresh, run.result, report);
    } else {
      // Every sample of every experiment is tens of MB per case: too much for docs/.
      TuningResult thinned = run.result;
      thin_for_figures(thinned, 1000);
      write_tuning_report_files(fresh, thinned, report);
      fs::remove(fresh / "responses.csv");
      fs::remove_all(fresh / "responses");
    }
    if (tc.name == "g1-paper") {
      // The speed figure: median of three runs of the same (deterministic) tune.
      std::vector<double> walls{rc.wall_seconds};
      for (int i = 0; i < 2; ++i) {
        const auto again = std::chrono::steady_clock::now();
        run_case(tc, ro);
        walls.push_back(seconds_since(again));
      }
      std::sort(walls.begin(), walls.end());
      rep.g1_tune_seconds = walls[1];
      rep.g1_tune_cycles = run.result.cycles;
    }
    run.result.responses.clear();  // the report has them; the doc needs the numbers only
    rc.result = run.result;
    uslc_results.push_back(run.result);
    rep.cases.push_back(std::move(rc));
  }

  if (o.seeds > 0) {
    for (const auto& tc : cases) {
      if (std::find(kBiasedCases.begin(), kBiasedCases.end(), tc.name) == kBiasedCases.end()) continue;
      progress(fmt::format("{} over seeds 1..{}", tc.name, o.seeds));
      const RunCaseOptions base = options_for(tc);
      std::vector<TuningResult> results(o.seeds);
      parallel_for(
          results.size(),
          [&](std::size_t i) {
            RunCaseOptions ro = base;
            ro.seed = i + 1;
            results[i] = run_case(tc, ro).result;
            results[i].responses.clear();
          },
          o.threads);
      rep.sweeps.push_back(summarize_seeds(tc.name, results));
    }
  }

  // Nelder-Mead through the same Environment and budget (not for the plant-change sequence):
  // both for the whole budget (the measure), and Nelder-Mead with the stops as USLC ran.
  for (std::size_t i = 0; i < cases.size(); ++i) {
    if (!cases[i].morphing.empty()) continue;
    progress(cases[i].name + " with Nelder-Mead");
    const auto whole_budget = [](TunerSettings& t) { t.threshold = 0.0, t.stop_when_target_met = false; };
    const auto to_goal = [](const TuningResult& r) { return r.converged ? std::optional<int>(r.experiments) : std::nullopt; };
    RunCaseOptions ro = options_for(cases[i]);
    ro.method = LearningMethod::nelder_mead;
    try {
      const CaseRun nm_goal = run_case(cases[i], ro);
      ro.adjust_tuner = whole_budget;
      const CaseRun nm = run_case(cases[i], ro);
      RunCaseOptions uo = options_for(cases[i]);
      uo.adjust_tuner = whole_budget;
      const CaseRun uslc = run_case(cases[i], uo);
      NelderMeadComparison c = compare_with_nelder_mead(cases[i].name, uslc.result, nm.result);
      c.uslc_experiments_to_goal = to_goal(uslc_results[i]);
      c.nm_experiments_to_goal = to_goal(nm_goal.result);
      rep.nelder_mead.push_back(std::move(c));
    } catch (const std::invalid_argument& e) {
      rep.nelder_mead_error = e.what();  // the baseline is not there (yet)
      rep.nelder_mead.clear();
      break;
    }
  }

  throw_if_interrupted();
  for (StagedFolder& r : reports) r.commit();
  write_file_atomically(figures / "reproduction.json", reproduction_json(rep).dump(2) + "\n");
  write_file_atomically(out / "REPRODUCTION.md", reproduction_markdown(rep));
  cleanup.keep = true;
  std::cout << "wrote " << (out / "REPRODUCTION.md").string() << " and " << figures.string() << "/\n";
  return 0;
}

}  // namespace

Action add_reproduce_command(CLI::App& app) {
  auto opt = std::make_shared<ReproduceOptions>();
  CLI::App* cmd = app.add_subcommand("reproduce", "Tune every paper case and write docs/REPRODUCTION.md");
  cmd->add_option("--out", opt->out, "Write REPRODUCTION.md and reproduction/ (the figures) here")
      ->capture_default_str();
  cmd->add_option("--cases", opt->cases, "Only these cases, comma-separated (e.g. g1-paper,g2b)");
  cmd->add_option("--seeds", opt->seeds, "Seeds of the biased cases' success rate (0: skip)")
      ->capture_default_str()
      ->check(whole_in_range(0, 100'000));
  cmd->add_option("--threads", opt->threads, "Worker threads for the seed sweeps")
      ->capture_default_str()
      ->check(whole_in_range(1, 4096));
  cmd->add_option("--policy", opt->policy, "Policy model file (default: the cases', models/uslc-policy.json)");
  cmd->add_flag("--keep-samples", opt->keep_samples,
                "Keep each report's responses.csv and draw every sample (by default the figures use at most 1000 per response)");
  cmd->add_flag("--surface", opt->surface, "Add the cost surface over (Kp, Kd) to each report (a few MB each)");
  cmd->add_flag("--quiet", opt->quiet, "No progress on stderr");
  return [opt] { return run_reproduce(*opt); };
}

}  // namespace uslc::cli
