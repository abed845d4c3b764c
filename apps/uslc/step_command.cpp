// uslc step: one closed-loop (or open-loop) step experiment and its indicators.

#include <fmt/format.h>

#include <cmath>
#include <iostream>
#include <cstdint>
#include <memory>
#include <optional>

#include "commands.hpp"
#include "uslc/experiment/step_experiment.hpp"
#include "uslc/methods/case_runner.hpp"
#include "uslc/metrics/evaluation.hpp"
#include "uslc/report/files.hpp"
#include "uslc/report/json.hpp"
#include "uslc/support/shown_input.hpp"

namespace uslc::cli {
namespace {

struct StepOptions {
  std::string case_file;
  std::string plant;
  std::string pid = "1,0,0";
  bool open_loop = false;
  std::string mode = "continuous";
  double ts = 0.001;
  double duration = 10.0;
  double amplitude = 1.0;
  double band = 0.02;
  bool json = false;
  std::string csv;
  std::optional<double> noise;  //!< measurement noise std, a fraction of |amplitude|
  std::uint64_t noise_seed = 0;
  SensorFlags sensor;  //!< coloured noise, drift, resolution
};

std::string time_text(double v) { return std::isfinite(v) ? fmt::format("{:.6g} s", v) : "n/a"; }
//! A percentage; "n/a" where it is undefined (a final value of 0, or a diverged response).
std::string percent_text(double v) { return std::isfinite(v) ? fmt::format("{:.4g} %", v) : "n/a"; }
std::string value_text(double v) { return std::isfinite(v) ? fmt::format("{:.6g}", v) : "n/a"; }
std::string time_text(const std::optional<double>& v) {
  return v ? time_text(*v) : std::string("not reached");
}

void print_table(const StepEvaluation& e, const std::string& plant, const PidSettings& pid,
                 bool open_loop, bool diverged) {
  const auto& s = e.standard;
  const auto& p = e.paper;
  const auto& i = e.integral;
  std::cout << "plant        " << shown_input(plant) << "\n";
  if (open_loop)
    std::cout << "controller   none (open loop)\n";
  else
    std::cout << fmt::format("controller   Kp={:.6g} Ki={:.6g} Kd={:.6g} N={:.6g}\n", pid.gains.kp,
                             pid.gains.ki, pid.gains.kd, pid.gains.n);
  if (diverged) {
    // Indicators of a response that ran away mean nothing: say so instead of printing nan.
    std::cout << "\nresponse     diverged (no indicators)\n";
    return;
  }
  std::cout << "\nstandard (python-control step_info)\n";
  std::cout << fmt::format("  rise time (10-90%)   {}\n", time_text(s.rise_time));
  std::cout << fmt::format("  settling time        {}\n", time_text(s.settling_time));
  std::cout << fmt::format("  overshoot            {}\n", percent_text(s.overshoot));
  std::cout << fmt::format("  undershoot           {}\n", percent_text(s.undershoot));
  std::cout << fmt::format("  peak                 {} at {}\n", value_text(s.peak),
                           time_text(s.peak_time));
  std::cout << fmt::format("  steady state         {}\n", value_text(s.steady_state));
  std::cout << "\npaper, eq. (2)\n";
  std::cout << fmt::format("  overshoot phi_sigma  {}\n", value_text(p.overshoot));
  std::cout << fmt::format("  error phi_e          {}\n", value_text(p.error));
  std::cout << fmt::format("  rise time phi_tr     {}\n", time_text(p.rise_time));
  std::cout << fmt::format("  95% time phi_tt      {}\n", time_text(p.settling_time));
  std::cout << "\nintegral criteria\n";
  std::cout << fmt::format("  IAE {:.6g}  ISE {:.6g}  ITAE {:.6g}  ITSE {:.6g}\n", i.iae, i.ise,
                           i.itae, i.itse);
  std::cout << fmt::format("  energy {:.6g}  peak |u| {:.6g}\n", i.energy, i.peak_abs_u);
}

//! What one step runs: from the flags alone, or from a case with the flags given overriding it.
struct StepSetup {
  Plant plant;
  PidSettings pid;
  ExperimentSettings experiment;
  EvaluationOptions evaluation;
  std::optional<TunerSettings> case_cost;  //!< the case's targets, weights and indicator set
};

bool given(const CLI::App& cmd, const char* option) { return cmd.get_option(option)->count() > 0; }

StepSetup setup_from_flags(const StepOptions& o) {
  if (o.plant.empty()) throw UsageError("--plant or --case is required");
  StepSetup setup{Plant(parse_transfer_function(o.plant)), {}, {}, {}, std::nullopt};
  if (!o.open_loop) setup.pid = parse_pid_option(o.pid);
  setup.experiment.sample_time = o.ts;
  setup.experiment.duration = o.duration;
  setup.experiment.amplitude = o.amplitude;
  return setup;
}

StepSetup setup_from_case(const StepOptions& o, const CLI::App& cmd) {
  const TuningCase c = load_case(o.case_file);
  StepSetup setup{given(cmd, "--plant") ? Plant(parse_transfer_function(o.plant)) : make_plant(c),
                  make_controller(c), make_experiment(c), {}, make_tuner_settings(c)};
  if (given(cmd, "--pid")) setup.pid.gains = parse_pid_option(o.pid).gains;
  if (o.open_loop) setup.pid = PidSettings{};
  if (given(cmd, "--ts")) setup.experiment.sample_time = o.ts;
  if (given(cmd, "--duration")) setup.experiment.duration = o.duration;
  if (given(cmd, "--amplitude")) setup.experiment.amplitude = o.amplitude;
  if (!given(cmd, "--band")) setup.evaluation.step_info.settling_band = c.target.settling_band;
  return setup;
}

StepSetup make_setup(const StepOptions& o, const CLI::App& cmd) {
  StepSetup setup = o.case_file.empty() ? setup_from_flags(o) : setup_from_case(o, cmd);
  setup.experiment.open_loop = o.open_loop;
  if (o.case_file.empty() || given(cmd, "--mode"))
    setup.experiment.mode = o.mode == "discrete" ? ControllerMode::discrete : ControllerMode::continuous;
  if (o.case_file.empty() || given(cmd, "--band")) {
    if (!(o.band > 0.0 && o.band < 1.0))
      throw UsageError("--band must be in (0, 1), got " + std::to_string(o.band));
    setup.evaluation.step_info.settling_band = o.band;
  }
  if (o.noise) setup.experiment.noise_std = *o.noise * std::abs(setup.experiment.amplitude);
  if (given(cmd, "--noise-seed")) setup.experiment.noise_seed = o.noise_seed;
  apply_sensor_flags(setup.experiment, o.sensor);
  setup.experiment.validate();
  setup.evaluation.steady_state = known_steady_state(setup.plant, setup.pid, setup.experiment);
  return setup;
}

}  // namespace

Action add_step_command(CLI::App& app) {
  auto opt = std::make_shared<StepOptions>();
  CLI::App* cmd = app.add_subcommand("step", "Run a step experiment and print its indicators");
  cmd->add_option("--case", opt->case_file,
                  "Take the plant, controller, experiment and cost targets from a case file; the "
                  "flags given override it");
  cmd->add_option("--plant", opt->plant, "Transfer function, e.g. \"8/(s^2+0.878*s+21.5)\"");
  cmd->add_option("--pid", opt->pid, "PID gains KP,KI,KD[,N] (N defaults to 100)");
  cmd->add_flag("--open-loop", opt->open_loop, "Measure the plant alone (step_info(G))");
  cmd->add_option("--mode", opt->mode, "continuous | discrete")->check(CLI::IsMember({"continuous", "discrete"}));
  cmd->add_option("--ts", opt->ts, "Sample time [s]");
  cmd->add_option("--duration", opt->duration, "Experiment window [s]");
  cmd->add_option("--amplitude", opt->amplitude, "Step amplitude");
  cmd->add_option("--band", opt->band, "Settling band (fraction)");
  cmd->add_flag("--json", opt->json, "Print one JSON object");
  cmd->add_option("--csv", opt->csv, "Write t,r,y,u samples to FILE");
  cmd->add_option("--noise", opt->noise,
                  "Measurement noise: Gaussian, std this fraction of |amplitude| (0.01: 1 %), held "
                  "over each sample")
      ->check(at_least(0.0));
  cmd->add_option("--noise-seed", opt->noise_seed, "Seed of the noise (default 0)")
      ->check(whole_at_least(0));
  add_sensor_options(*cmd, opt->sensor);
  return [opt, cmd] {
    if (!opt->csv.empty()) check_output_file(opt->csv, "--csv");
    const StepSetup setup = make_setup(*opt, *cmd);
    const ExperimentSettings& s = setup.experiment;
    const StepResponse response = run_step_experiment(setup.plant, setup.pid, s);
    StepEvaluation e = evaluate_response(response.sampled(), setup.evaluation);
    // With a case, J is the tuner's: its targets, weights, scale and indicator set.
    if (setup.case_cost) e.cost = tuning_cost(e, *setup.case_cost, s.duration - s.t0, s.amplitude);
    if (!opt->csv.empty()) write_file_atomically(opt->csv, response_csv(response));
    if (response.diverged)
      std::cerr << fmt::format("uslc: warning: the response diverged at t = {:.6g} s\n", response.t.back());
    const std::string targets = setup.case_cost ? "the case's targets" : "the paper's targets";
    if (opt->json) {
      nlohmann::json j = to_json(e);
      j["diverged"] = response.diverged;
      std::cout << j.dump(2) << "\n";
    } else {
      print_table(e, setup.plant.describe(), setup.pid, s.open_loop, response.diverged);
      if (!response.diverged) std::cout << fmt::format("\ncost J ({})  {:.6g}\n", targets, e.cost);
    }
    return 0;
  };
}

}  // namespace uslc::cli
