#include "uslc/methods/plant_case.hpp"

#include <algorithm>
#include <cmath>
#include <complex>
#include <cstdio>
#include <limits>
#include <numbers>
#include <stdexcept>

#include "uslc/analysis/identification.hpp"
#include "uslc/analysis/loop_margins.hpp"
#include "uslc/experiment/step_experiment.hpp"
#include "uslc/metrics/step_info.hpp"
#include "uslc/plant/plant.hpp"
#include "uslc/tuning/environment.hpp"

namespace uslc {
namespace {

std::string number(double v) {
  char buffer[40];
  std::snprintf(buffer, sizeof buffer, "%.17g", v);
  return buffer;
}

//! A TOML basic string: quotes, backslashes and control characters escaped.
std::string toml_string(std::string_view text) {
  std::string out = "\"";
  for (const char c : text) {
    const auto u = static_cast<unsigned char>(c);
    if (c == '"' || c == '\\') {
      out += '\\';
      out += c;
    } else if (u < 0x20 || u == 0x7f) {
      char buffer[8];
      std::snprintf(buffer, sizeof buffer, "\\u%04x", u);
      out += buffer;
    } else {
      out += c;
    }
  }
  return out + "\"";
}

}  // namespace

SpecLimits spec_limits(TuningSpec spec) {
  switch (spec) {
    case TuningSpec::robust:
      return {1.4, 0.02};
    case TuningSpec::balanced:
      return {1.6, 0.05};
    case TuningSpec::fast:
      return {2.0, 0.10};
  }
  return {1.6, 0.05};
}

std::string_view to_string(TuningSpec spec) {
  switch (spec) {
    case TuningSpec::robust:
      return "robust";
    case TuningSpec::balanced:
      return "balanced";
    case TuningSpec::fast:
      return "fast";
  }
  return "balanced";
}

std::optional<TuningSpec> parse_tuning_spec(std::string_view name) {
  for (const TuningSpec s : {TuningSpec::robust, TuningSpec::balanced, TuningSpec::fast})
    if (to_string(s) == name) return s;
  return std::nullopt;
}

namespace {

//! The rule's gains, made safe on a model fitted to the probe's own step: a lightly damped
//! plant's residence time is short against its ringing (ah-resonant-w1: T = 1.1 s while its
//! mode decays over 10 s; G1: T = 0.04 s against 2 s), and there Ki = 2 Kp/T gives an unstable
//! loop. While the model's loop is unstable or its Ms above kStartMs (the tuner's default
//! limit: a start need only be safe), Ki is halved, after ten halvings Kp and Kd with it (at
//! most twenty). Without a fit (no usable step), the rule's.
constexpr double kStartMs = 2.0;

PidGains safe_start(const OpenLoopProbe& probe, PidGains g) {
  const std::optional<TransferFunction> model = probe_model(probe);
  if (!model) return g;
  for (int halvings = 0; halvings < 20; ++halvings) {
    const LoopMargins m = loop_margins(*model, g);
    if (m.stable && m.ms <= kStartMs) break;
    g.ki *= 0.5;
    if (halvings >= 10) g.kp *= 0.5, g.kd *= 0.5;
  }
  return g;
}

//! The 2 % settling time of the probe's step (0 for a ramp or where it is not defined). A
//! lightly damped plant rings far longer than its residence time says (G1: T = 0.04 s, its
//! mode decays over 9 s), and a window of 15 T hides what a loop leaves of that mode.
double open_loop_settling_time(const OpenLoopProbe& probe) {
  if (probe.integrating || probe.response.t.empty()) return 0.0;
  const StepResponse& r = probe.response;
  const double settle = standard_step_info(r.t, r.y, r.t0).settling_time;
  return std::isfinite(settle) ? settle : 0.0;
}

//! The start from the relay's point G(jw) = rho exp(j phi) (Åström and Hägglund's
//! "modified Ziegler-Nichols"): the PID that moves that point to where the loop crosses over
//! with 60 deg of phase margin, C(jw) G(jw) = exp(j (-180 + 60) deg), with Ti = 4 Td:
//! arg C = theta = -120 deg - phi, |C| = 1/rho, so Kp = cos(theta)/rho and w Td = x with
//! x - 1/(4x) = tan(theta). N = 20/T as the batch's rule. Its stability cannot be checked
//! without a model of the unstable plant: the first closed-loop experiment shows it, within
//! the safety bounds.
constexpr double kRelayPhaseMargin = 60.0 * std::numbers::pi / 180.0;

PidGains relay_start(const RelayProbe& relay, double time_scale) {
  const double rho = std::abs(relay.point), phi = std::arg(relay.point), w = relay.frequency;
  const double theta = -std::numbers::pi + kRelayPhaseMargin - phi;
  const double tan_theta = std::tan(theta);
  const double x = 0.5 * (tan_theta + std::sqrt(tan_theta * tan_theta + 1.0));
  const double kp = std::cos(theta) / rho, td = x / w;
  return {kp, kp / (4.0 * td), kp * td, 20.0 / time_scale};
}


//! The targets, window and limits of the rule on time scale t under `spec`.
void set_relative_targets(TuningCase& c, double t, TuningSpec spec) {
  c.experiment.sample_time = 15.0 * t / 1500.0;
  c.target.indicators = IndicatorSet::paper;
  c.target.scale = CostScale::relative;
  const SpecLimits limits = spec_limits(spec);
  c.target.values = {limits.max_overshoot, 0.01, 1.5 * t, 1.0 * t};
  c.learning.max_sensitivity = limits.max_sensitivity;
  c.learning.overshoot_limit = limits.max_overshoot;
}

//! An open-loop unstable plant's case: the relay's start, a window of 15 T. Its time scale T is
//! half the relay's period, pi/w: where the phase is -120 deg, w T is 2.2 to 3.5 on a
//! delay-dominant lag, a lag-dominant one and a double lag (e^-s/(0.1s+1), e^-0.1s/(s+1),
//! 1/(s+1)^2, against their residence times), so pi/w is the batch's T within a factor 1.5.
TuningCase case_for_unstable_plant(const std::string& transfer_function, const RelayProbe& relay,
                                   TuningSpec spec, double amplitude) {
  const double t = relay.half_period();
  if (!std::isfinite(t) || !(t > 0.0) || !std::isfinite(std::abs(relay.point)) ||
      !(std::abs(relay.point) > 0.0))
    throw std::invalid_argument("the relay test gave no usable point (w = " +
                                number(relay.frequency) + " rad/s)");
  TuningCase c;
  c.source = "--plant";
  c.name = "plant";
  c.description = "open-loop unstable plant probed by a relay test: |G(jw)| = " +
                  number(std::abs(relay.point)) + ", phase " +
                  number(std::arg(relay.point) * 180.0 / std::numbers::pi) + " deg at w = " +
                  number(relay.frequency) + " rad/s, T = " + number(t) + " s; spec " +
                  std::string(to_string(spec));
  c.plant.transfer_function = transfer_function;
  c.controller.gains = relay_start(relay, t);
  c.experiment.amplitude = amplitude;
  c.experiment.duration = 15.0 * t;
  set_relative_targets(c, t, spec);
  return c;
}

}  // namespace

std::optional<TransferFunction> probe_model(const OpenLoopProbe& probe) {
  if (probe.relay) {
    // b/(s - a) through the relay's point: 1/G(jw) = (jw - a)/b, so b = w / Im(1/G) and
    // a = -b Re(1/G); a > 0 (unstable) for any phase in (-180, -90) deg.
    const std::complex<double> inverse = 1.0 / probe.relay->point;
    const double w = probe.relay->frequency;
    if (!(inverse.imag() > 0.0) || !std::isfinite(inverse.real())) return std::nullopt;
    const double b = w / inverse.imag(), a = -b * inverse.real();
    return TransferFunction::from_coefficients({b}, {1.0, -a});
  }
  const StepResponse* responses[] = {&probe.response};
  IdentificationOptions o;
  o.time_scale = probe.time_scale;
  const std::optional<IdentifiedModel> fit = identify_model(responses, o);
  if (!fit) return std::nullopt;
  return fit->model;
}

TuningCase case_for_plant(const std::string& transfer_function, const OpenLoopProbe& probe,
                          TuningSpec spec, double amplitude) {
  if (probe.relay) return case_for_unstable_plant(transfer_function, *probe.relay, spec, amplitude);
  const double k = probe.gain, t = probe.time_scale;
  if (!std::isfinite(k) || !std::isfinite(t) || !(t > 0.0) || k == 0.0)
    throw std::invalid_argument("the open-loop step gave no usable gain and time scale (K = " +
                                number(k) + ", T = " + number(t) + " s)");
  if (k < 0.0)
    throw std::invalid_argument("the plant's gain is negative (K = " + number(k) +
                                "): uslc tunes positive gains; negate the plant's input or output");
  TuningCase c;
  c.source = "--plant";
  c.name = "plant";
  c.description = std::string(probe.integrating ? "integrating" : "self-regulating") +
                  " plant probed open loop: K = " + number(k) + ", T = " + number(t) + " s; spec " +
                  std::string(to_string(spec));
  c.plant.transfer_function = transfer_function;
  // The batch's rule, but for an integrating plant (K a velocity gain [1/s]): there Kp = 0.3/K
  // with Ki = 2 Kp/T is unstable (ah-integrating: phase margin -7 deg), so Kp = 0.3/(K T), the
  // loop's crossover near 0.3/T, and Ti = 8 T, within SIMC's 4 (tau_c + theta) for the same Kp
  // (phase margins 54-61 deg on 1/(s(1+s)), exp(-s)/s, exp(-5s)/s, 1/(s(1+10s)), the batch's).
  const double kp = probe.integrating ? 0.3 / (k * t) : 0.3 / k;
  const double ki = probe.integrating ? kp / (8.0 * t) : 2.0 * kp / t;
  c.controller.gains = safe_start(probe, {kp, ki, 0.1 * kp * t, 20.0 / t});
  c.experiment.amplitude = amplitude;
  c.experiment.duration = std::max(15.0 * t, open_loop_settling_time(probe));
  set_relative_targets(c, t, spec);
  return c;
}

std::string case_toml(const TuningCase& c) {
  const PidGains& g = c.controller.gains;
  const PaperTarget& v = c.target.values;
  std::string out = "name = " + toml_string(c.name) + "\n";
  if (!c.description.empty()) out += "description = " + toml_string(c.description) + "\n";
  if (c.plant.transfer_function)
    out += "\n[plant]\ntransfer_function = " + toml_string(*c.plant.transfer_function) + "\n";
  out += "\n[controller]\nkp = " + number(g.kp) + "\nki = " + number(g.ki) +
         "\nkd = " + number(g.kd) + "\nn = " + number(g.n) + "\n";
  // What the --plant flags may set beyond the rule: written only when set, so the rule's case
  // stays the batch's.
  if (c.controller.mode == ControllerMode::discrete) out += "mode = \"discrete\"\n";
  if (std::isfinite(c.controller.u_min)) out += "u_min = " + number(c.controller.u_min) + "\n";
  if (std::isfinite(c.controller.u_max)) out += "u_max = " + number(c.controller.u_max) + "\n";
  out += "\n[experiment]\namplitude = " + number(c.experiment.amplitude) +
         "\nduration = " + number(c.experiment.duration) +
         "\nsample_time = " + number(c.experiment.sample_time) + "\n";
  out += "\n[target]\nindicators = " + toml_string(to_string(c.target.indicators)) + "\nscale = " +
         toml_string(c.target.scale == CostScale::relative ? "relative" : "absolute") +
         "\novershoot = " + number(v.overshoot) + "\nerror = " + number(v.error) +
         "\nrise_time = " + number(v.rise_time) + "\nsettling_time = " + number(v.settling_time) +
         "\n";
  if (std::isfinite(c.safety.y_min) || std::isfinite(c.safety.y_max)) {
    out += "\n[safety]\n";
    if (std::isfinite(c.safety.y_min)) out += "y_min = " + number(c.safety.y_min) + "\n";
    if (std::isfinite(c.safety.y_max)) out += "y_max = " + number(c.safety.y_max) + "\n";
  }
  out += "\n[learning]\nmethod = " + toml_string(to_string(c.learning.method)) +
         "\ncycles = " + std::to_string(c.learning.cycles) +
         "\nmax_sensitivity = " + number(c.learning.max_sensitivity) + "\n";
  if (std::isfinite(c.learning.overshoot_limit))
    out += "overshoot_limit = " + number(c.learning.overshoot_limit) + "\n";
  return out;
}

OpenLoopProbe probe_transfer_function(const TransferFunction& tf, double amplitude,
                                      const SafetyLimits& limits) {
  const Plant plant(tf);
  const auto run = [&](const ExperimentSettings& s) {
    StepResponse r = run_step_experiment(plant, PidSettings{}, s);
    abort_at_bound(r, limits, plant, PidSettings{}, s);
    return r;
  };
  OpenLoopProbeOptions o;
  o.amplitude = amplitude;
  try {
    return probe_open_loop(run, o);
  } catch (const OpenLoopUnstable& unstable) {
    return probe_unstable_plant(unstable, run, amplitude);
  }
}

OpenLoopProbe probe_unstable_plant(const OpenLoopUnstable& unstable, const RelayRunner& run,
                                   double amplitude) {
  RelayProbeOptions ro;
  ro.amplitude = std::abs(amplitude);
  OpenLoopProbe p;
  p.gain = p.time_scale = std::numeric_limits<double>::quiet_NaN();
  p.relay = probe_relay(run, ro);
  p.experiments = unstable.experiments + p.relay->experiments;
  p.window = unstable.response.duration;
  p.response = unstable.response;
  return p;
}

}  // namespace uslc
