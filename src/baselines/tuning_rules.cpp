#include "uslc/baselines/tuning_rules.hpp"

#include <nlopt.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>
#include <vector>

#include "recorder.hpp"

namespace uslc {
namespace {

struct FitData {
  std::span<const double> t, u;
  std::vector<double> y;  // y - y(0)
  std::vector<double> z;  // the unit-gain model response (work buffer)
};

//! u(time) by linear interpolation on the sample grid (0 before the first sample: at rest).
double input_at(const FitData& d, double time) {
  if (time <= d.t.front()) return time < d.t.front() ? 0.0 : d.u.front();
  const auto it = std::upper_bound(d.t.begin(), d.t.end(), time);
  if (it == d.t.end()) return d.u.back();
  const std::size_t k = static_cast<std::size_t>(it - d.t.begin());
  const double w = (time - d.t[k - 1]) / (d.t[k] - d.t[k - 1]);
  return d.u[k - 1] + w * (d.u[k] - d.u[k - 1]);
}

//! Sum of squares of y - K z for the best K at (T, L); K is written to gain.
double sse(FitData& d, double time_constant, double delay, double& gain) {
  const std::size_t n = d.y.size();
  d.z[0] = 0.0;
  for (std::size_t k = 0; k + 1 < n; ++k) {
    const double h = d.t[k + 1] - d.t[k];
    const double a = std::exp(-h / time_constant);
    d.z[k + 1] = a * d.z[k] + (1.0 - a) * input_at(d, d.t[k] + 0.5 * h - delay);
  }
  double yz = 0.0, zz = 0.0, yy = 0.0;
  for (std::size_t k = 0; k < n; ++k) yz += d.y[k] * d.z[k], zz += d.z[k] * d.z[k], yy += d.y[k] * d.y[k];
  gain = zz > 0.0 ? yz / zz : 0.0;
  return std::max(0.0, yy - gain * yz);
}


double fit_objective(unsigned, const double* x, double*, void* p) {
  double gain = 0.0;
  return sse(*static_cast<FitData*>(p), std::exp(x[0]), x[1], gain);
}

}  // namespace

FopdtModel fit_fopdt(std::span<const double> t, std::span<const double> u, std::span<const double> y) {
  if (t.size() != u.size() || t.size() != y.size())
    throw std::invalid_argument("FOPDT fit: t, u and y must have the same length");
  if (t.size() < 10) throw std::invalid_argument("FOPDT fit: needs at least 10 samples");
  double umin = u[0], umax = u[0];
  for (double v : u) umin = std::min(umin, v), umax = std::max(umax, v);
  if (!(umax > umin) && u[0] == 0.0) throw std::invalid_argument("FOPDT fit: the input never moves");
  for (std::size_t k = 0; k < t.size(); ++k)
    if (!std::isfinite(t[k]) || !std::isfinite(u[k]) || !std::isfinite(y[k]))
      throw std::invalid_argument("FOPDT fit: non-finite sample");
  FitData d{t, u, std::vector<double>(y.size()), std::vector<double>(y.size())};
  for (std::size_t k = 0; k < y.size(); ++k) d.y[k] = y[k] - y[0];
  const double window = t.back() - t.front();
  const double ts = window / static_cast<double>(t.size() - 1);
  const double lt_lo = std::log(ts), lt_hi = std::log(10.0 * window);
  const double l_hi = 0.5 * window;

  // Coarse grid, then a local refinement from its best point.
  constexpr int kGrid = 24;
  double best[2] = {0.5 * (lt_lo + lt_hi), 0.0}, best_sse = std::numeric_limits<double>::infinity();
  for (int i = 0; i < kGrid; ++i)
    for (int j = 0; j < kGrid; ++j) {
      const double x[2] = {lt_lo + (lt_hi - lt_lo) * i / (kGrid - 1), l_hi * j / (kGrid - 1)};
      const double v = fit_objective(2, x, nullptr, &d);
      if (v < best_sse) best_sse = v, best[0] = x[0], best[1] = x[1];
    }
  nlopt_opt opt = nlopt_create(NLOPT_LN_BOBYQA, 2);
  const double lo[2] = {lt_lo, 0.0}, hi[2] = {lt_hi, l_hi};
  nlopt_set_lower_bounds(opt, lo);
  nlopt_set_upper_bounds(opt, hi);
  const double step[2] = {(lt_hi - lt_lo) / kGrid, l_hi / kGrid};
  nlopt_set_initial_step(opt, step);
  nlopt_set_min_objective(opt, fit_objective, &d);
  nlopt_set_maxeval(opt, 400);
  nlopt_set_xtol_rel(opt, 1e-8);
  double x[2] = {best[0], best[1]}, f = best_sse;
  nlopt_optimize(opt, x, &f);
  nlopt_destroy(opt);
  if (!(f <= best_sse)) x[0] = best[0], x[1] = best[1];

  FopdtModel m;
  m.time_constant = std::exp(x[0]);
  m.delay = x[1];
  const double s = sse(d, m.time_constant, m.delay, m.gain);
  m.rms_error = std::sqrt(s / static_cast<double>(y.size()));
  return m;
}

PidGains rule_gains(TuningRule rule, const FopdtModel& m, double n) {
  const double K = m.gain, T = m.time_constant, L = m.delay;
  if (!(std::isfinite(K) && K > 0.0)) throw std::invalid_argument("tuning rule: model gain K must be > 0, got " + std::to_string(K));
  if (!(std::isfinite(T) && T > 0.0)) throw std::invalid_argument("tuning rule: time constant T must be > 0, got " + std::to_string(T));
  if (!(std::isfinite(L) && L > 0.0)) throw std::invalid_argument("tuning rule: delay L must be > 0, got " + std::to_string(L));
  double kp = 0.0, ti = 0.0, td = 0.0;
  switch (rule) {
    case TuningRule::ziegler_nichols:
      kp = 1.2 * T / (K * L), ti = 2.0 * L, td = 0.5 * L;
      break;
    case TuningRule::simc: {
      const double tc = L;  // Skogestad's "tight control" choice
      kp = T / (K * (tc + L)), ti = std::min(T, 4.0 * (tc + L)), td = 0.0;
      break;
    }
    case TuningRule::amigo:
      kp = (0.2 + 0.45 * T / L) / K;
      ti = L * (0.4 * L + 0.8 * T) / (L + 0.1 * T);
      td = 0.5 * L * T / (0.3 * L + T);
      break;
  }
  return {kp, kp / ti, kp * td, n};
}

RuleRun run_tuning_rule(Environment& env, TuningRule rule, const PidGains& initial,
                        const TunerSettings& settings, const CycleCallback& on_cycle) {
  const Move name = rule == TuningRule::ziegler_nichols ? Move::ziegler_nichols
                    : rule == TuningRule::simc          ? Move::simc
                                                        : Move::amigo;
  detail::Recorder rec(env, initial, settings, on_cycle);
  RuleRun out;
  rec.run(initial, Move::step_test);
  if (rec.stop_reason() != StopReason::none || settings.max_cycles < 2) {
    out.result = rec.finish(StopReason::cycles);
    return out;
  }
  const StepResponse& r = rec.last_response();
  std::string failure;
  PidGains gains;
  try {
    out.model = fit_fopdt(r.t, r.u, r.y);
    out.fitted = true;
    FopdtModel m = out.model;
    m.delay = std::max({m.delay, m.time_constant / 20.0, env.settings().sample_time});
    gains = rule_gains(rule, m, initial.n);
  } catch (const std::invalid_argument& e) {
    failure = e.what();
  }
  if (failure.empty()) {
    const GainLimits& l = settings.limits;
    gains.kp = std::clamp(gains.kp, l.min.kp, l.max.kp);
    gains.ki = std::clamp(gains.ki, l.min.ki, l.max.ki);
    gains.kd = std::clamp(gains.kd, l.min.kd, l.max.kd);
    rec.run(gains, name);
  }
  out.result = failure.empty() ? rec.finish(StopReason::rule)
                               : rec.finish(StopReason::fit_failed, failure);
  return out;
}

TuningResult tune_by_rule(Environment& env, TuningRule rule, const PidGains& initial,
                          const TunerSettings& settings, const CycleCallback& on_cycle) {
  return run_tuning_rule(env, rule, initial, settings, on_cycle).result;
}

}  // namespace uslc
