// uslc margins: the stability margins of a PID loop on a transfer function (docs/CLI.md).

#include <fmt/format.h>

#include <cmath>
#include <iostream>
#include <memory>

#include "commands.hpp"
#include "uslc/analysis/loop_margins.hpp"
#include "uslc/report/json.hpp"
#include "uslc/support/shown_input.hpp"

namespace uslc::cli {
namespace {

struct MarginsOptions {
  std::string plant;
  std::string pid;
  bool json = false;
};

std::string at_frequency(double w) {
  return std::isfinite(w) ? fmt::format(" at {:.4g} rad/s", w) : std::string();
}

void print_margins(const LoopMargins& m, const std::string& plant, const PidGains& k) {
  std::cout << "plant          " << shown_input(plant) << "\n";
  std::cout << fmt::format("controller     Kp={:.6g} Ki={:.6g} Kd={:.6g} N={:.6g}\n", k.kp, k.ki,
                           k.kd, k.n);
  std::cout << "closed loop    " << (m.stable ? "stable" : "UNSTABLE") << "\n";
  if (std::isinf(m.gain_margin))
    std::cout << "gain margin    infinite (the phase never crosses -180 deg)\n";
  else
    std::cout << fmt::format("gain margin    {:.4g} ({:.4g} dB){}\n", m.gain_margin,
                             to_decibels(m.gain_margin), at_frequency(m.phase_crossover));
  if (std::isinf(m.phase_margin))
    std::cout << "phase margin   infinite (|L| never crosses 1)\n";
  else
    std::cout << fmt::format("phase margin   {:.4g} deg{}\n", m.phase_margin,
                             at_frequency(m.gain_crossover));
  std::cout << fmt::format("delay margin   {:.4g} s\n", m.delay_margin);
  std::cout << fmt::format("Ms             {:.4g}{}\n", m.ms, at_frequency(m.ms_frequency));
  std::cout << fmt::format("Mt             {:.4g}\n", m.mt);
}

}  // namespace

Action add_margins_command(CLI::App& app) {
  auto opt = std::make_shared<MarginsOptions>();
  CLI::App* cmd = app.add_subcommand(
      "margins", "Gain, phase and delay margins, Ms and Mt of a PID loop on a transfer function");
  cmd->add_option("--plant", opt->plant, "Transfer function, e.g. \"exp(-2*s)/(10*s+1)\"")
      ->required();
  cmd->add_option("--pid", opt->pid, "PID gains KP,KI,KD[,N] (N defaults to 100)")->required();
  cmd->add_flag("--json", opt->json, "Print one JSON object (an infinite margin is null)");
  return [opt] {
    const TransferFunction plant = parse_transfer_function(opt->plant);
    const PidSettings pid = parse_pid_option(opt->pid);
    const LoopMargins m = loop_margins(plant, pid.gains);
    if (opt->json) {
      nlohmann::json j = to_json(m);
      j["plant"] = plant.to_string();
      j["pid"] = to_json(pid.gains);
      std::cout << j.dump(2) << "\n";
    } else {
      print_margins(m, opt->plant, pid.gains);
    }
    return 0;
  };
}

}  // namespace uslc::cli
