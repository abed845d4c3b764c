#include "uslc/report/run_summary.hpp"

#include <numbers>

#include <cmath>
#include <limits>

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

nlohmann::json run_json(const TuningResult& result, const SummaryMargins& margins,
                        const OpenLoopProbe* probe, int replayed_cycles) {
  nlohmann::json j = tuning_json(result, replayed_cycles);
  j["summary"] = summary_json(result, margins);
  if (probe) {
    j["probe"] = probe_json(*probe);
    j["experiments_with_probe"] = result.experiments + probe->experiments;
  }
  return j;
}

}  // namespace uslc
