// uslc bench sim: uslc's exact closed-loop simulation against scipy.signal.lsim and Octave
// control's lsim, in one run: G2A, plants of order 1 to 8, and batch throughput.

#include <fmt/format.h>
#include <unistd.h>

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <memory>
#include <nlohmann/json.hpp>
#include <optional>
#include <random>
#include <sstream>

#include "commands.hpp"
#include "uslc/experiment/batch.hpp"
#include "uslc/experiment/step_experiment.hpp"
#include "uslc/io/files.hpp"
#include "uslc/io/process.hpp"
#include "uslc/report/files.hpp"

#ifndef USLC_SOURCE_DIR
#define USLC_SOURCE_DIR "."
#endif

namespace uslc::cli {
namespace {

struct BenchSimOptions {
  bool json = false;
  int samples = 10000;
  int repeats = 21;
  int peer_repeats = 7;
  int max_order = 8;
  int batch = 400;
  int threads = 2;
  std::string peers = "scipy,octave";
};

std::filesystem::path peers_dir() {
  if (const char* dir = std::getenv("USLC_PEERS_DIR")) return dir;
  return std::filesystem::path(USLC_SOURCE_DIR) / "bench" / "peers";
}

template <class F>
double median_us(int repeats, F&& f) {
  std::vector<double> times;
  for (int i = 0; i < repeats; ++i) {
    const auto start = std::chrono::steady_clock::now();
    f();
    times.push_back(std::chrono::duration<double, std::micro>(std::chrono::steady_clock::now() - start).count());
  }
  std::nth_element(times.begin(), times.begin() + times.size() / 2, times.end());
  return times[times.size() / 2];
}

nlohmann::json matrix_json(const Eigen::MatrixXd& m) {
  nlohmann::json rows = nlohmann::json::array();
  for (int i = 0; i < m.rows(); ++i) {
    nlohmann::json row = nlohmann::json::array();
    for (int j = 0; j < m.cols(); ++j) row.push_back(m(i, j));
    rows.push_back(row);
  }
  return rows;
}

//! Runs a peer on request; returns its {"systems": [{"median_us", "y"}, ...]} reply. Both run
//! without a shell. scipy reads the request on stdin and answers on stdout; Octave (whose stdout
//! also carries package messages) reads and writes files named on its command line, in a fresh
//! private temporary folder (mkdtemp), never at a guessable name.
nlohmann::json run_peer(const std::string& peer, const nlohmann::json& request) {
  namespace fs = std::filesystem;
  const bool octave = peer == "octave";
  const std::string script = octave ? "octave_lsim.m" : "scipy_lsim.py";
  const fs::path path = peers_dir() / script;
  if (!fs::exists(path)) throw std::runtime_error("bench: peer script not found: " + path.string());
  ProgramRun run;
  run.stderr_to = ProgramOutput::inherit;
  std::optional<StagedFolder> scratch;  // never committed: removed on every outcome
  if (octave) {
    scratch.emplace(fs::temp_directory_path() / "uslc-bench-octave", "bench");
    write_file_atomically(scratch->path() / "request.json", request.dump());
    run.argv = {"octave-cli", "--no-gui", "--norc", "--quiet", "--no-history", path.string(),
                (scratch->path() / "request.json").string(), (scratch->path() / "reply.json").string()};
  } else {
    run.argv = {"/usr/bin/python3", path.string()};
    run.input = request.dump();
  }
  ProgramResult result;
  try {
    result = run_program(run);
  } catch (const std::runtime_error& e) {
    throw std::runtime_error(fmt::format("bench: {} (is {} installed? run scripts/setup)", e.what(),
                                         octave ? "octave-control" : "python3-scipy"));
  }
  std::string reply = result.out;
  if (octave && fs::exists(scratch->path() / "reply.json")) {
    std::ifstream in(scratch->path() / "reply.json");
    std::stringstream text;
    text << in.rdbuf();
    reply = text.str();
  }
  if (!result.succeeded())
    throw std::runtime_error(fmt::format("bench: {} {} (is {} installed? run scripts/setup)", script,
                                         result.describe(), octave ? "octave-control" : "python3-scipy"));
  try {
    nlohmann::json j = nlohmann::json::parse(reply);
    if (j.at("systems").size() != request.at("systems").size()) throw std::runtime_error("wrong number of systems");
    return j;
  } catch (const std::exception& e) {
    throw std::runtime_error(fmt::format("bench: {} answered garbage: {}", script, e.what()));
  }
}

//! One closed loop to time: the plant under a continuous PID, a unit step.
struct SimCase {
  std::string name;
  int order = 0;  //!< of the plant
  Plant plant;
  PidSettings pid;
  ExperimentSettings settings;
};

//! The closed loop's reference-to-output part, as the peers get it.
nlohmann::json peer_system(const SimCase& c, const StepResponse& response) {
  const StateSpace loop = closed_loop_state_space(c.plant.lti(), c.pid);
  return {{"a", matrix_json(loop.a)},
          {"b", matrix_json(loop.b.col(0))},
          {"c", matrix_json(loop.c.row(0))},
          {"d", matrix_json(loop.d.block(0, 0, 1, 1))},
          {"t", response.t},
          {"amplitude", c.settings.amplitude}};
}

//! 1/(s+1)^n under a PI-D (Kp, Ki, Kd, N) = (0.5, 0.5/n, 0.1 n, 10): stable for n = 1..8 (the
//! slowest closed-loop pole is checked), sampled over 10 n s, the loop's time scale.
SimCase order_case(int n, int samples) {
  std::vector<double> den{1.0};
  for (int k = 0; k < n; ++k) {
    std::vector<double> next(den.size() + 1, 0.0);
    for (std::size_t i = 0; i < den.size(); ++i) {
      next[i] += den[i];
      next[i + 1] += den[i];
    }
    den = next;
  }
  SimCase c{fmt::format("1/(s+1)^{}", n), n, Plant(TransferFunction::from_coefficients({1.0}, den)), {}, {}};
  c.pid.gains = {0.5, 0.5 / n, 0.1 * n, 10.0};
  c.settings.sample_time = 1e-3 * n;
  c.settings.duration = c.settings.sample_time * (samples - 1);
  const StateSpace loop = closed_loop_state_space(c.plant.lti(), c.pid);
  if (Eigen::EigenSolver<Eigen::MatrixXd>(loop.a).eigenvalues().real().maxCoeff() >= 0.0)
    throw std::logic_error("bench: the order-" + std::to_string(n) + " loop is unstable");
  return c;
}

//! Case B's G2A (Table 1) under a continuous PID: a 6-state closed loop (the issue-2 figure).
SimCase g2a_case(int samples) {
  SimCase c{"G2A", 4, Plant(parse_transfer_function("(0.069s^2+8.41s+0.91)/(s^4+25.14s^3+161.8s^2+16.75s+1.28)")),
            {}, {}};
  c.pid.gains = {4.0, 2.0, 0.5, 100.0};
  c.settings.sample_time = 0.001;
  c.settings.duration = c.settings.sample_time * (samples - 1);
  return c;
}

double load_average() {
  std::ifstream in("/proc/loadavg");
  double one = -1.0;
  in >> one;
  return one;
}

//! Experiments per second of run_batch on G1's case-A experiment (4001 samples, the tuner's
//! workload) with gains spread +-20% around (90, 3, 1): median of 5 runs of `count` jobs.
nlohmann::json bench_batch(int count, int threads) {
  const Plant plant(parse_transfer_function("8/(s^2+0.878*s+21.5)"));
  ExperimentSettings s;
  s.duration = 2.0;
  s.sample_time = 5e-4;
  std::mt19937_64 rng(1);
  std::uniform_real_distribution<double> spread(0.8, 1.2);
  std::vector<ExperimentJob> jobs;
  for (int i = 0; i < count; ++i) {
    PidSettings pid;
    pid.gains = {90.0 * spread(rng), 3.0 * spread(rng), 1.0 * spread(rng), 100.0};
    jobs.push_back({plant, pid, s});
  }
  nlohmann::json runs = nlohmann::json::array();
  std::vector<int> thread_counts{1};
  if (threads > 1) thread_counts.push_back(threads);
  for (int t : thread_counts) {
    std::size_t samples = 0;
    const double us = median_us(5, [&] {
      const auto responses = run_batch(jobs, t);
      samples = responses.front().y.size();
    });
    runs.push_back({{"form", "run_batch"},
                    {"threads", t},
                    {"seconds", us * 1e-6},
                    {"experiments_per_second", count / (us * 1e-6)},
                    {"samples_per_experiment", samples}});
  }
  // The tuner's and the dataset's form: each worker reuses one response's buffers.
  int generation = 0;
  for (int t : thread_counts) {
    std::vector<StepResponse> buffers(t);
    std::vector<double> finals(jobs.size());
    std::atomic<int> next_buffer{0};
    const double us = median_us(5, [&] {
      next_buffer = 0;
      const int run = ++generation;  // each worker claims a buffer once per run
      parallel_for(
          jobs.size(),
          [&](std::size_t i) {
            thread_local int seen = 0, mine = 0;
            if (seen != run) seen = run, mine = next_buffer++;
            StepResponse& r = buffers[mine];
            run_step_experiment(jobs[i].plant, jobs[i].pid, jobs[i].settings, r);
            finals[i] = r.y.back();
          },
          t);
    });
    runs.push_back({{"form", "parallel_for, reused buffers"},
                    {"threads", t},
                    {"seconds", us * 1e-6},
                    {"experiments_per_second", count / (us * 1e-6)},
                    {"samples_per_experiment", buffers[0].y.size()}});
  }
  return {{"case", "G1 = 8/(s^2+0.878s+21.5), continuous PID near (90, 3, 1, 100), 2 s at 0.5 ms"},
          {"experiments", count},
          {"runs", runs}};
}

int bench_sim(const BenchSimOptions& opt) {
  if (opt.samples < 2) throw UsageError("--samples must be >= 2");
  if (opt.repeats < 1 || opt.peer_repeats < 1) throw UsageError("--repeats and --peer-repeats must be >= 1");
  if (opt.max_order < 1 || opt.max_order > 8) throw UsageError("--max-order must be in 1..8");
  if (opt.batch < 1) throw UsageError("--batch must be >= 1");
  if (opt.threads < 1) throw UsageError("--threads must be >= 1");
  std::vector<std::string> peers;
  for (std::size_t start = 0; start <= opt.peers.size();) {
    const std::size_t comma = std::min(opt.peers.find(',', start), opt.peers.size());
    const std::string peer = opt.peers.substr(start, comma - start);
    if (peer != "scipy" && peer != "octave") throw UsageError("--peers: unknown peer '" + peer + "' (scipy, octave)");
    peers.push_back(peer);
    start = comma + 1;
  }
  const double load_before = load_average();

  std::vector<SimCase> cases{g2a_case(opt.samples)};
  for (int n = 1; n <= opt.max_order; ++n) cases.push_back(order_case(n, opt.samples));
  std::vector<StepResponse> responses(cases.size());
  std::vector<double> uslc_us(cases.size());
  nlohmann::json request = {{"repeats", opt.peer_repeats}, {"systems", nlohmann::json::array()}};
  for (std::size_t i = 0; i < cases.size(); ++i) {
    std::cerr << "bench sim: uslc " << cases[i].name << "\n";
    uslc_us[i] = median_us(opt.repeats, [&] {
      responses[i] = run_step_experiment(cases[i].plant, cases[i].pid, cases[i].settings);
    });
    if (responses[i].diverged) throw std::logic_error("bench: " + cases[i].name + " diverged");
    request["systems"].push_back(peer_system(cases[i], responses[i]));
  }
  std::vector<nlohmann::json> rows(cases.size());
  for (std::size_t i = 0; i < cases.size(); ++i) {
    rows[i] = {{"plant", cases[i].name},
               {"order", cases[i].order},
               {"states", closed_loop_state_space(cases[i].plant.lti(), cases[i].pid).a.rows()},
               {"samples", responses[i].y.size()},
               {"sample_time", cases[i].settings.sample_time},
               {"gains", {cases[i].pid.gains.kp, cases[i].pid.gains.ki, cases[i].pid.gains.kd, cases[i].pid.gains.n}},
               {"uslc_us", uslc_us[i]},
               {"peers", nlohmann::json::object()}};
  }
  for (const std::string& peer : peers) {
    std::cerr << "bench sim: running " << (peer == "octave" ? "Octave control lsim" : "scipy.signal.lsim")
              << " on " << cases.size() << " loops...\n";
    const nlohmann::json reply = run_peer(peer, request);
    for (std::size_t i = 0; i < cases.size(); ++i) {
      const auto& r = reply["systems"][i];
      const auto y = r.at("y").get<std::vector<double>>();
      if (y.size() != responses[i].y.size())
        throw std::runtime_error(fmt::format("bench: {} returned {} samples for {}, not {}", peer, y.size(),
                                             cases[i].name, responses[i].y.size()));
      double max_error = 0.0;
      for (std::size_t k = 0; k < y.size(); ++k) max_error = std::max(max_error, std::abs(y[k] - responses[i].y[k]));
      const double us = r.at("median_us").get<double>();
      rows[i]["peers"][peer] = {{"us", us}, {"speedup", us / uslc_us[i]}, {"max_abs_error", max_error}};
    }
  }
  std::cerr << "bench sim: batch throughput (" << opt.batch << " experiments)...\n";
  const nlohmann::json batch = bench_batch(opt.batch, opt.threads);
  const double load_after = load_average();

  // The G2A figure keeps its flat keys (the issue-2 target reads them).
  const nlohmann::json& g2a = rows[0];
  nlohmann::json result = {{"samples", opt.samples}, {"uslc_us", uslc_us[0]}};
  for (const std::string& peer : peers) {
    const auto& p = g2a["peers"][peer];
    const std::string prefix = peer == "scipy" ? "" : peer + "_";
    result[peer + "_us"] = p["us"];
    result[prefix + "speedup"] = p["speedup"];
    result[prefix + "max_abs_error"] = p["max_abs_error"];
  }
  result["repeats"] = {{"uslc", opt.repeats}, {"peers", opt.peer_repeats}};
  result["g2a"] = g2a;
  result["orders"] = nlohmann::json(std::vector<nlohmann::json>(rows.begin() + 1, rows.end()));
  result["batch"] = batch;
  result["load_average"] = {{"before", load_before}, {"after", load_after}, {"cpus", ::sysconf(_SC_NPROCESSORS_ONLN)}};

  if (opt.json) {
    std::cout << result.dump(2) << "\n";
    return 0;
  }
  std::cout << fmt::format("closed-loop unit steps under a continuous PID; uslc median of {}, peers median of {}\n",
                           opt.repeats, opt.peer_repeats);
  std::cout << fmt::format("{:<12} {:>6} {:>7} {:>11}", "plant", "states", "samples", "uslc [us]");
  for (const std::string& peer : peers)
    std::cout << fmt::format(" {:>11} {:>8} {:>9}", peer + " [us]", "speedup", "max err");
  std::cout << "\n";
  for (const auto& row : rows) {
    std::cout << fmt::format("{:<12} {:>6} {:>7} {:>11.1f}", row["plant"].get<std::string>(), row["states"].get<int>(),
                             row["samples"].get<int>(), row["uslc_us"].get<double>());
    for (const std::string& peer : peers) {
      const auto& p = row["peers"][peer];
      std::cout << fmt::format(" {:>11.1f} {:>7.0f}x {:>9.2g}", p["us"].get<double>(), p["speedup"].get<double>(),
                               p["max_abs_error"].get<double>());
    }
    std::cout << "\n";
  }
  std::cout << fmt::format("batch: {} experiments of {}\n", batch["experiments"].get<int>(),
                           batch["case"].get<std::string>());
  for (const auto& run : batch["runs"])
    std::cout << fmt::format("  {:<30} {} thread(s): {:.0f} experiments/s\n", run["form"].get<std::string>(),
                             run["threads"].get<int>(), run["experiments_per_second"].get<double>());
  std::cout << fmt::format("load average {:.2f} before, {:.2f} after, {} cpus\n", load_before, load_after,
                           ::sysconf(_SC_NPROCESSORS_ONLN));
  return 0;
}

}  // namespace

Action add_bench_command(CLI::App& app) {
  CLI::App* bench = app.add_subcommand("bench", "Measure uslc against its peers");
  bench->require_subcommand(1);
  auto sim_opt = std::make_shared<BenchSimOptions>();
  CLI::App* sim =
      bench->add_subcommand("sim", "Closed-loop simulation speed and accuracy against scipy and Octave control");
  sim->add_flag("--json", sim_opt->json, "Print one JSON object");
  sim->add_option("--samples", sim_opt->samples, "Samples per response");
  sim->add_option("--repeats", sim_opt->repeats, "Timed repetitions for the uslc median");
  sim->add_option("--peer-repeats", sim_opt->peer_repeats, "Timed repetitions for the peers' medians");
  sim->add_option("--max-order", sim_opt->max_order, "Plants 1/(s+1)^n for n = 1..this (at most 8)");
  sim->add_option("--batch", sim_opt->batch, "Experiments per batch-throughput run");
  sim->add_option("--threads", sim_opt->threads, "Worker threads for the batch throughput");
  sim->add_option("--peers", sim_opt->peers, "Comma-separated peers: scipy, octave");
  const Action tuning = add_bench_tuning_command(*bench);  // bench_tuning.cpp
  return [bench, sim, sim_opt, tuning] {
    if (bench->got_subcommand(sim)) return bench_sim(*sim_opt);
    if (bench->got_subcommand("tuning")) return tuning();
    return 2;
  };
}

}  // namespace uslc::cli
