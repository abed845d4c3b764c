// uslc tune --plant: the case from a first open-loop experiment; the engineer's summary.

#include "tune_parts.hpp"

#include <fmt/format.h>

#include <cmath>
#include <iostream>
#include <numbers>
#include <stdexcept>

#include "commands.hpp"
#include "uslc/control/pid_forms.hpp"
#include "uslc/methods/plant_case.hpp"
#include "uslc/support/shown_input.hpp"

namespace uslc::cli {
namespace {

TuningSpec spec_named(const std::optional<std::string>& name) {
  if (!name) return TuningSpec::balanced;
  const std::optional<TuningSpec> spec = parse_tuning_spec(*name);
  if (!spec)
    throw UsageError("--spec: unknown spec '" + shown_input(*name) +
                     "' (robust, balanced or fast)");
  return *spec;
}

bool discrete(const PlantFlags& f) { return f.mode.value_or("continuous") == "discrete"; }

//! What can be refused before the plant is touched.
void check_flags(const PlantFlags& f) {
  for (const auto& [name, v] : {std::pair{"--u-min", f.u_min}, std::pair{"--u-max", f.u_max}})
    if (v && !std::isfinite(*v)) throw UsageError(std::string(name) + " must be a finite number");
  if (f.u_min && f.u_max && !(*f.u_min < *f.u_max))
    throw UsageError("--u-min " + shown_number(*f.u_min) + " must be below --u-max " +
                     shown_number(*f.u_max));
  const double a = f.amplitude.value_or(1.0);
  if ((f.u_min && a < *f.u_min) || (f.u_max && a > *f.u_max))
    throw UsageError("--amplitude " + shown_number(a) +
                     ": the open-loop probe steps the plant's input to it, outside [--u-min, "
                     "--u-max]; lower --amplitude");
  if (f.ts && !discrete(f))
    throw UsageError("--ts is the discrete controller's sample time: it needs --mode discrete");
  for (const auto& [name, v] : {std::pair{"--y-min", f.y_min}, std::pair{"--y-max", f.y_max}})
    if (v && !std::isfinite(*v)) throw UsageError(std::string(name) + " must be a finite number");
  const double lo = f.y_min.value_or(-INFINITY), hi = f.y_max.value_or(INFINITY);
  if (!(lo < 0.0 && hi > 0.0) || !(lo < a && a < hi))
    throw UsageError("the output bounds [--y-min, --y-max] must hold the plant at rest (0) and the "
                     "setpoint (--amplitude " + shown_number(a) + ") inside them");
}

//! The probe's stops: the output bounds.
SafetyLimits probe_limits(const PlantFlags& f) {
  SafetyLimits l;
  l.y_min = f.y_min.value_or(l.y_min);
  l.y_max = f.y_max.value_or(l.y_max);
  return l;
}

OpenLoopProbe probe_plant(const PlantFlags& f, const TransferFunction& tf) {
  try {
    return probe_transfer_function(tf, f.amplitude.value_or(1.0), probe_limits(f));
  } catch (const std::runtime_error& e) {
    throw UsageError("--plant " + shown_input(f.transfer_function) + ": " + e.what());
  }
}

//! A setpoint the output limits cannot hold at rest can never be reached: refused up front.
void check_reachable(const PlantFlags& f, const OpenLoopProbe& p) {
  if (p.integrating) return;  // at rest u = 0
  const double a = f.amplitude.value_or(1.0), u_rest = a / p.gain;
  if ((f.u_min && u_rest < *f.u_min) || (f.u_max && u_rest > *f.u_max))
    throw UsageError(fmt::format(
        "the setpoint {} needs u = {:.4g} at rest (the plant's gain is {:.4g}), outside [--u-min, "
        "--u-max]: lower --amplitude or widen the limits",
        shown_number(a), u_rest, p.gain));
}

void apply_flags(const PlantFlags& f, const OpenLoopProbe& p, TuningCase& c) {
  if (f.max_overshoot_percent) {
    c.target.values.overshoot = *f.max_overshoot_percent / 100.0;
    c.learning.overshoot_limit = c.target.values.overshoot;
    c.description += fmt::format(", overshoot at most {:.4g} %", *f.max_overshoot_percent);
  }
  if (f.max_sensitivity) {
    c.learning.max_sensitivity = *f.max_sensitivity;
    c.description += fmt::format(", Ms <= {:.4g}", *f.max_sensitivity);
  }
  if (f.u_min) c.controller.u_min = *f.u_min;
  if (f.u_max) c.controller.u_max = *f.u_max;
  if (f.y_min) c.safety.y_min = *f.y_min;
  if (f.y_max) c.safety.y_max = *f.y_max;
  if (!discrete(f)) return;
  c.controller.mode = ControllerMode::discrete;
  if (!f.ts) return;  // the rule's sample time, T/100
  if (*f.ts > p.time_scale / 10.0)
    throw UsageError(fmt::format(
        "--ts {}: the plant's time scale is T = {:.4g} s, and the loop needs ts <= T/10 = {:.4g} s",
        shown_number(*f.ts), p.time_scale, p.time_scale / 10.0));
  c.experiment.sample_time = *f.ts;
}

std::string g4(double v) { return std::isnan(v) ? std::string("-") : fmt::format("{:.4g}", v); }


//! The case from a probe: the rule, the flags, read back from its own text (what runs is
//! exactly what --print-case prints, checked as a case file is). `source` names the plant in
//! messages; `note` ends the description.
PlantCase case_of_probe(const PlantFlags& f, OpenLoopProbe probe, const std::string& plant,
                        const std::string& source, const std::string& note) {
  PlantCase out;
  out.probe = std::move(probe);
  TuningCase c;
  try {
    c = case_for_plant(plant, out.probe, spec_named(f.spec), f.amplitude.value_or(1.0));
  } catch (const std::invalid_argument& e) {
    throw UsageError(source + ": " + e.what());
  }
  c.description += note;
  check_reachable(f, out.probe);
  apply_flags(f, out.probe, c);
  out.toml = case_toml(c);
  try {
    out.tuning_case = parse_case(out.toml, source);
  } catch (const std::invalid_argument& e) {
    throw UsageError(e.what());
  }
  return out;
}

//! An open-loop unstable plant process: its relay tests, if its hello offers them.
OpenLoopProbe relay_probe_process(ProcessEnvironment& env, const OpenLoopUnstable& unstable,
                                  double amplitude, bool& peer_failed) {
  if (!env.runs_relay_tests())
    throw std::runtime_error(std::string(unstable.what()) +
                     "; the plant process runs no relay tests (its hello names no \"relay\" "
                     "among its \"experiments\", docs/PROTOCOL.md): give a case file with "
                     "stabilising gains");
  const RelayRunner run = [&](const ExperimentSettings& s) {
    try {
      return env.run_relay_test(s.relay_amplitude, s.relay_hysteresis, s.duration,
                                s.sample_time, s.divergence_limit);
    } catch (...) {
      peer_failed = true;
      throw;
    }
  };
  return probe_unstable_plant(unstable, run, amplitude);
}

}  // namespace

PlantCase derive_plant_case(const PlantFlags& f) {
  spec_named(f.spec);
  check_flags(f);
  TransferFunction tf;
  try {
    tf = parse_transfer_function(f.transfer_function);
  } catch (const std::invalid_argument& e) {
    throw UsageError("--plant: " + std::string(e.what()));
  }
  return case_of_probe(f, probe_plant(f, tf), f.transfer_function,
                       "--plant " + shown_input(f.transfer_function), "");
}

PlantCase derive_process_case(const PlantFlags& f, ProcessOptions peer) {
  spec_named(f.spec);
  check_flags(f);
  const double a = f.amplitude.value_or(1.0);
  ExperimentSettings x;  // each probe step sets its own window and sampling
  x.open_loop = true;
  x.amplitude = a;
  PidSettings none;  // zero gains: the request's shape, and where the peer is left at bye
  if (f.u_min) none.u_min = *f.u_min;
  if (f.u_max) none.u_max = *f.u_max;
  ProcessEnvironment env(std::move(peer), none, x);
  env.set_abort_limits(probe_limits(f));
  bool peer_failed = false;
  const OpenLoopRunner run = [&](const ExperimentSettings& s) {
    try {
      return env.run_open_loop_step(s.amplitude, s.duration, s.sample_time);
    } catch (...) {
      peer_failed = true;
      throw;
    }
  };
  OpenLoopProbeOptions po;
  po.amplitude = a;
  OpenLoopProbe probe;
  try {
    try {
      probe = probe_open_loop(run, po);
    } catch (const OpenLoopUnstable& e) {
      probe = relay_probe_process(env, e, a, peer_failed);
    }
  } catch (const std::runtime_error& e) {
    if (peer_failed) throw;
    throw UsageError("--plant-process: " + std::string(e.what()));
  }
  env.close();
  const std::optional<TransferFunction> model = probe_model(probe);
  if (!model)
    throw UsageError("--plant-process: no model fits the probe's open-loop step (the report needs "
                     "a nominal model): give a case file");
  return case_of_probe(f, std::move(probe), model->to_string(), "--plant-process",
                       "; [plant] is the model fitted to that step, for the report only: the "
                       "experiments run in the plant process");
}

std::string spec_line(const SpecCheck& c) {
  if (!c.met) return "  spec: MISSED: " + c.why;
  return fmt::format("  spec: met (overshoot {:.4g} % <= {:.4g} %, Ms {:.4g} <= {:.4g})",
                     c.overshoot_percent, c.max_overshoot_percent, c.ms, c.max_sensitivity);
}

std::string probe_line(const OpenLoopProbe& p, int tuning_experiments) {
  const int all = tuning_experiments + p.experiments;
  if (const auto& r = p.relay)
    return fmt::format(
        "  first experiments: {} open-loop steps (open-loop unstable plant), then {} relay tests "
        "(|G|={:.4g}, phase {:.4g} deg at {:.4g} rad/s, T={:.4g} s); experiments in all {}",
        p.experiments - r->experiments, r->experiments, std::abs(r->point),
        std::arg(r->point) * 180.0 / std::numbers::pi, r->frequency, r->half_period(), all);
  return fmt::format(
      "  first experiment: {} open-loop steps ({} plant, K={:.4g}{}, T={:.4g} s); experiments in "
      "all {}",
      p.experiments, p.integrating ? "integrating" : "self-regulating", p.gain,
      p.integrating ? " 1/s" : "", p.time_scale, all);
}

void print_engineer_summary(const CaseRun& run, const SummaryMargins& sm) {
  const PidGains& g = run.result.best_gains;
  const StandardPidGains s = standard_form(g);
  std::cout << fmt::format(
      "  parallel form, C = Kp + Ki/s + Kd s/(s/N + 1):        Kp={} Ki={} Kd={} N={} rad/s\n",
      g4(g.kp), g4(g.ki), g4(g.kd), g4(g.n));
  std::cout << fmt::format(
      "  standard form, C = Kp (1 + 1/(Ti s) + Td s/(Tf s + 1)): Kp={} Ti={} s Td={} s Tf={} s\n",
      g4(s.kp), g4(s.ti), g4(s.td), g4(s.tf));
  if (!sm.margins) {
    std::cout << "  margins: none (" << sm.why << ")\n";
    return;
  }
  const LoopMargins& m = *sm.margins;
  const std::string on = fmt::format(
      "  margins on the {}{}: ",
      sm.model == "plant model" ? "plant model" : "model identified from the verified response",
      run.tuning_case.controller.mode == ControllerMode::discrete
          ? " (continuous PID: the sampling is left out)"
          : "");
  // An unstable loop has no margins to read: its Ms and crossings mean nothing.
  if (!m.stable) {
    std::cout << on << "closed loop UNSTABLE, do not use these gains\n";
    return;
  }
  std::cout << on << fmt::format("Ms={} GM={} ({} dB) PM={} deg, closed loop stable\n", g4(m.ms),
                                 g4(m.gain_margin), g4(to_decibels(m.gain_margin)), g4(m.phase_margin));
}

}  // namespace uslc::cli
