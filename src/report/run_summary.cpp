#include "uslc/report/run_summary.hpp"

#include <cmath>
#include <cstdio>
#include <limits>
#include <numbers>

#include "uslc/control/pid_forms.hpp"
#include "uslc/report/json.hpp"
#include "uslc/report/tuning_report.hpp"

namespace uslc {

nlohmann::json summary_json(const TuningResult& result, const SummaryMargins& sm) {
  const PidGains& g = result.best_gains;
  const StandardPidGains s = standard_form(g);
  const Verification& v = result.verification;
  const StandardStepInfo& i = v.evaluation.standard;
  constexpr double none = std::numeric_limits<double>::quiet_NaN();  // null in the JSON
  const auto shown = [&](double x) { return v.ran && std::isfinite(x) ? x : none; };
  nlohmann::json j;
  j["gains"] = {{"parallel", {{"kp", g.kp}, {"ki", g.ki}, {"kd", g.kd}, {"n", g.n}}},
                {"standard", {{"kp", s.kp}, {"ti", s.ti}, {"td", s.td}, {"tf", s.tf}}}};
  j["verified"] = v.verified;
  j["overshoot"] = shown(i.overshoot);
  j["rise_time"] = shown(i.rise_time);
  j["settling_time"] = shown(i.settling_time);
  j["peak_abs_u"] = shown(v.peak_abs_u);
  j["ms_estimate"] = shown(v.evaluation.sensitivity ? v.evaluation.sensitivity->peak : none);
  j["margins"] = sm.margins ? to_json(*sm.margins) : nlohmann::json();
  j["margins_model"] = sm.model;
  if (!sm.margins) j["margins_why_none"] = sm.why;
  return j;
}

nlohmann::json probe_json(const OpenLoopProbe& p) {
  nlohmann::json j = {{"integrating", p.integrating}, {"gain", p.gain},
                      {"time_scale", p.time_scale}, {"experiments", p.experiments},
                      {"window", p.window}, {"relay", nullptr}};
  if (const auto& r = p.relay)  // an open-loop unstable plant: gain and time_scale are null
    j["relay"] = {{"frequency", r->frequency},
                  {"magnitude", std::abs(r->point)},
                  {"phase_deg", std::arg(r->point) * 180.0 / std::numbers::pi},
                  {"relay_amplitude", r->relay_amplitude},
                  {"hysteresis", r->hysteresis},
                  {"output_amplitude", r->output_amplitude},
                  {"experiments", r->experiments}};
  return j;
}

namespace {

std::string g4(double v) {
  char buffer[32];
  std::snprintf(buffer, sizeof buffer, "%.4g", v);
  return buffer;
}

}  // namespace

SpecCheck check_spec(const TuningResult& result, const SummaryMargins& sm,
                     const CaseLearning& limits) {
  const Verification& v = result.verification;
  SpecCheck c;
  c.max_overshoot_percent = 100.0 * limits.overshoot_limit;
  c.max_sensitivity = limits.max_sensitivity;
  c.overshoot_percent = v.verified ? v.evaluation.standard.overshoot : NAN;
  if (sm.margins && sm.margins->stable)
    c.ms = sm.margins->ms;
  else if (v.verified && v.evaluation.sensitivity)
    c.ms = v.evaluation.sensitivity->peak;
  const auto miss = [&c](const std::string& what) { c.why += (c.why.empty() ? "" : ", ") + what; };
  if (!v.verified) miss("not verified");
  if (v.verified && !(c.overshoot_percent <= c.max_overshoot_percent))
    miss("overshoot " + g4(c.overshoot_percent) + " % > " + g4(c.max_overshoot_percent) + " %");
  if (c.max_sensitivity > 0.0 && !(c.ms <= c.max_sensitivity))
    miss(std::isnan(c.ms) ? std::string("Ms unknown")
                          : "Ms " + g4(c.ms) + " > " + g4(c.max_sensitivity));
  c.met = c.why.empty();
  return c;
}

nlohmann::json run_json(const TuningResult& result, const SummaryMargins& margins,
                        const ProbedCase* probed, int replayed_cycles) {
  nlohmann::json j = tuning_json(result, replayed_cycles);
  j["summary"] = summary_json(result, margins);
  if (probed) {
    j["probe"] = probe_json(probed->probe);
    j["experiments_with_probe"] = result.experiments + probed->probe.experiments;
    const SpecCheck c = check_spec(result, margins, probed->limits);
    j["spec"] = {{"met", c.met},  // NaN goes out as null
                 {"why", c.why},
                 {"overshoot", c.overshoot_percent},
                 {"max_overshoot", c.max_overshoot_percent},
                 {"ms", c.ms},
                 {"max_sensitivity", c.max_sensitivity}};
  }
  return j;
}

}  // namespace uslc
