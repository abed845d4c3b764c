#include "uslc/report/json.hpp"

#include <cmath>

namespace uslc {
namespace {

nlohmann::json number(double v) { return std::isfinite(v) ? nlohmann::json(v) : nlohmann::json(); }
nlohmann::json number(const std::optional<double>& v) { return v ? number(*v) : nlohmann::json(); }

}  // namespace

nlohmann::json to_json(const StepEvaluation& e) {
  const auto& s = e.standard;
  const auto& p = e.paper;
  const auto& i = e.integral;
  nlohmann::json out = {
      {"standard",
       {{"rise_time", number(s.rise_time)},
        {"settling_time", number(s.settling_time)},
        {"overshoot", number(s.overshoot)},
        {"undershoot", number(s.undershoot)},
        {"peak", number(s.peak)},
        {"peak_time", number(s.peak_time)},
        {"steady_state", number(s.steady_state)}}},
      {"paper",
       {{"overshoot", number(p.overshoot)},
        {"error", number(p.error)},
        {"rise_time", number(p.rise_time)},
        {"settling_time", number(p.settling_time)}}},
      {"iae", number(i.iae)},
      {"ise", number(i.ise)},
      {"itae", number(i.itae)},
      {"itse", number(i.itse)},
      {"energy", number(i.energy)},
      {"peak_u", number(i.peak_abs_u)},
      {"cost", number(e.cost)},
      {"noise", {{"std", number(e.noise_std)}, {"denoised", e.denoised}}},
  };
  if (e.sensitivity) {
    // The model-free Ms estimate, when the tuner asked for it.
    out["sensitivity"] = {{"peak", number(e.sensitivity->peak)},
                          {"frequency", number(e.sensitivity->frequency)},
                          {"reliable", e.sensitivity->reliable},
                          {"issue", std::string(to_string(e.sensitivity->issue))},
                          {"tail_deviation", number(e.sensitivity->tail_deviation)},
                          {"tail_creeping", e.sensitivity->tail_creeping},
                          {"tail_extrapolated", e.sensitivity->tail_extrapolated},
                          {"tail_growing", e.sensitivity->tail_growing}};
  }
  return out;
}

nlohmann::json to_json(const PidGains& g) {
  return {{"kp", g.kp}, {"ki", g.ki}, {"kd", g.kd}, {"n", g.n}};
}

nlohmann::json to_json(const LoopMargins& m) {
  return {{"stable", m.stable},
          {"gain_margin", number(m.gain_margin)},
          {"gain_margin_db", number(to_decibels(m.gain_margin))},
          {"phase_crossover", number(m.phase_crossover)},
          {"phase_margin", number(m.phase_margin)},
          {"gain_crossover", number(m.gain_crossover)},
          {"delay_margin", number(m.delay_margin)},
          {"ms", number(m.ms)},
          {"ms_frequency", number(m.ms_frequency)},
          {"mt", number(m.mt)}};
}

}  // namespace uslc
