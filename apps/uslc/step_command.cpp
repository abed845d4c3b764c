// uslc step: one closed-loop (or open-loop) step experiment and its indicators.

#include <fmt/format.h>

#include <cmath>
#include <iostream>
#include <memory>

#include "commands.hpp"
#include "uslc/experiment/step_experiment.hpp"
#include "uslc/metrics/evaluation.hpp"
#include "uslc/report/files.hpp"
#include "uslc/report/json.hpp"
#include "uslc/support/shown_input.hpp"

namespace uslc::cli {
namespace {

struct StepOptions {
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
};

PidSettings parse_pid(const std::string& text) {
  const std::vector<double> v = parse_number_list(text, "--pid");
  if (v.size() != 3 && v.size() != 4)
    throw UsageError("--pid: expected KP,KI,KD[,N], got '" + shown_input(text) + "'");
  PidSettings pid;
  pid.gains = {v[0], v[1], v[2], v.size() == 4 ? v[3] : 100.0};
  pid.validate();
  return pid;
}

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
  std::cout << fmt::format("\ncost J (eq. 4-5)       {:.6g}\n", e.cost);
}

}  // namespace

Action add_step_command(CLI::App& app) {
  auto opt = std::make_shared<StepOptions>();
  CLI::App* cmd = app.add_subcommand("step", "Run a step experiment and print its indicators");
  cmd->add_option("--plant", opt->plant, "Transfer function, e.g. \"8/(s^2+0.878*s+21.5)\"")->required();
  cmd->add_option("--pid", opt->pid, "PID gains KP,KI,KD[,N] (N defaults to 100)");
  cmd->add_flag("--open-loop", opt->open_loop, "Measure the plant alone (step_info(G))");
  cmd->add_option("--mode", opt->mode, "continuous | discrete")->check(CLI::IsMember({"continuous", "discrete"}));
  cmd->add_option("--ts", opt->ts, "Sample time [s]");
  cmd->add_option("--duration", opt->duration, "Experiment window [s]");
  cmd->add_option("--amplitude", opt->amplitude, "Step amplitude");
  cmd->add_option("--band", opt->band, "Settling band (fraction)");
  cmd->add_flag("--json", opt->json, "Print one JSON object");
  cmd->add_option("--csv", opt->csv, "Write t,r,y,u samples to FILE");
  return [opt] {
    if (!opt->csv.empty()) check_output_file(opt->csv, "--csv");
    const Plant plant(parse_transfer_function(opt->plant));
    const PidSettings pid = opt->open_loop ? PidSettings{} : parse_pid(opt->pid);
    ExperimentSettings s;
    s.sample_time = opt->ts;
    s.duration = opt->duration;
    s.amplitude = opt->amplitude;
    s.open_loop = opt->open_loop;
    s.mode = opt->mode == "discrete" ? ControllerMode::discrete : ControllerMode::continuous;
    s.validate();
    EvaluationOptions eval;
    eval.step_info.settling_band = opt->band;
    if (!(opt->band > 0.0 && opt->band < 1.0))
      throw UsageError("--band must be in (0, 1), got " + std::to_string(opt->band));
    eval.steady_state = known_steady_state(plant, pid, s);
    const StepResponse response = run_step_experiment(plant, pid, s);
    const StepEvaluation e = evaluate_response(response.sampled(), eval);
    if (!opt->csv.empty()) write_file_atomically(opt->csv, response_csv(response));
    if (response.diverged)
      std::cerr << fmt::format("uslc: warning: the response diverged at t = {:.6g} s\n", response.t.back());
    if (opt->json) {
      nlohmann::json j = to_json(e);
      j["diverged"] = response.diverged;
      std::cout << j.dump(2) << "\n";
    } else {
      print_table(e, plant.describe(), pid, s.open_loop, response.diverged);
    }
    return 0;
  };
}

}  // namespace uslc::cli
