#include "uslc/baselines/mrac.hpp"

#include <algorithm>
#include <cmath>
#include <numbers>
#include <stdexcept>
#include <string>
#include <vector>

#include "recorder.hpp"

namespace uslc {
namespace {

//! x'' + 2 z w x' + w^2 x = w^2 in(t), in linearly interpolated between samples: RK4 with
//! substeps of at most 0.1/w.
std::vector<double> through_model(const std::vector<double>& t, const std::vector<double>& in,
                                  const ReferenceModel& m) {
  const double w = m.frequency, z = m.damping;
  std::vector<double> out(t.size(), 0.0);
  double x = 0.0, v = 0.0;
  const auto f = [&](double xx, double vv, double input, double& dx, double& dv) {
    dx = vv;
    dv = w * w * (input - xx) - 2.0 * z * w * vv;
  };
  for (std::size_t k = 0; k + 1 < t.size(); ++k) {
    const double h_all = t[k + 1] - t[k];
    const int m_sub = std::max(1, static_cast<int>(std::ceil(h_all * w / 0.1)));
    const double h = h_all / m_sub;
    for (int s = 0; s < m_sub; ++s) {
      const double a = static_cast<double>(s) / m_sub, b = (s + 0.5) / m_sub, c = (s + 1.0) / m_sub;
      const double i0 = in[k] + a * (in[k + 1] - in[k]), i1 = in[k] + b * (in[k + 1] - in[k]),
                   i2 = in[k] + c * (in[k + 1] - in[k]);
      double k1x, k1v, k2x, k2v, k3x, k3v, k4x, k4v;
      f(x, v, i0, k1x, k1v);
      f(x + 0.5 * h * k1x, v + 0.5 * h * k1v, i1, k2x, k2v);
      f(x + 0.5 * h * k2x, v + 0.5 * h * k2v, i1, k3x, k3v);
      f(x + h * k3x, v + h * k3v, i2, k4x, k4v);
      x += h / 6.0 * (k1x + 2 * k2x + 2 * k3x + k4x);
      v += h / 6.0 * (k1v + 2 * k2v + 2 * k3v + k4v);
    }
    out[k + 1] = x;
  }
  return out;
}

}  // namespace

void MracOptions::validate() const {
  auto require = [](bool ok, const char* what) {
    if (!ok) throw std::invalid_argument(std::string("mrac: ") + what);
  };
  require(std::isfinite(adaptation_gain) && adaptation_gain > 0.0, "adaptation_gain must be > 0");
  require(std::isfinite(worse_factor) && worse_factor >= 1.0, "worse_factor must be >= 1");
  require(std::isfinite(min_adaptation_gain) && min_adaptation_gain > 0.0 &&
              min_adaptation_gain < adaptation_gain,
          "min_adaptation_gain must be in (0, adaptation_gain)");
}

ReferenceModel reference_model(const TunerSettings& s) {
  const double os = std::clamp(s.cost.target.overshoot, 0.005, 0.9);
  const double lo = std::log(os);
  const double z = -lo / std::sqrt(std::numbers::pi * std::numbers::pi + lo * lo);
  const double tr = s.cost.target.rise_time;
  if (!(std::isfinite(tr) && tr > 0.0)) throw std::invalid_argument("mrac: target rise time must be > 0");
  const double w = s.indicators == IndicatorSet::paper
                       ? (std::numbers::pi - std::acos(z)) / (tr * std::sqrt(1.0 - z * z))
                       : (1.0 - 0.4167 * z + 2.917 * z * z) / tr;
  return {z, w};
}

TuningResult tune_mrac(Environment& env, const PidGains& initial, const TunerSettings& settings,
                       const MracOptions& options, const CycleCallback& on_cycle) {
  options.validate();
  detail::Recorder rec(env, initial, settings, on_cycle);
  const ReferenceModel model = reference_model(settings);
  double gamma = options.adaptation_gain;
  PidGains current = initial;
  rec.run(current, Move::mrac, gamma);
  while (rec.stop_reason() == StopReason::none) {
    if (gamma < options.min_adaptation_gain) return rec.finish(StopReason::stalled);
    const auto& history = rec.result().history;
    const CycleRecord& last = history.back();
    std::size_t index = history.size() - 1;  // the response the gradient comes from
    if (last.diverged || last.cost > options.worse_factor * rec.result().best_cost) {
      // The adaptation went the wrong way: back to the best gains (the last accepted), slower.
      current = rec.result().best_gains;
      gamma *= 0.5;
      while (index > 0 && !history[index].accepted) --index;
    } else {
      current = last.gains;
    }
    const StepResponse& r = rec.result().responses[index];
    const std::size_t n = r.t.size();
    std::vector<double> ym(n, 0.0), pe(n), pi(n, 0.0), pd(n, 0.0), step_in(n);
    for (std::size_t k = 0; k < n; ++k) {
      step_in[k] = r.t[k] >= r.t0 ? r.amplitude : 0.0;
      pe[k] = r.r[k] - r.y[k];
      if (k > 0) {
        const double h = r.t[k] - r.t[k - 1];
        pi[k] = pi[k - 1] + 0.5 * h * (pe[k] + pe[k - 1]);
        // Derivative on the measurement (no setpoint kick), filtered at N.
        const double a = std::exp(-current.n * h);
        pd[k] = a * pd[k - 1] + (1.0 - a) * (-(r.y[k] - r.y[k - 1]) / h);
      }
    }
    ym = through_model(r.t, step_in, model);
    const std::vector<double>* reg[3] = {&pe, &pi, &pd};
    double* gain[3] = {&current.kp, &current.ki, &current.kd};
    PidGains proposal = current;
    double* prop[3] = {&proposal.kp, &proposal.ki, &proposal.kd};
    for (int j = 0; j < 3; ++j) {
      const std::vector<double> psi = through_model(r.t, *reg[j], model);
      double g = 0.0, hh = 0.0;
      for (std::size_t k = 1; k < n; ++k) {
        const double h = r.t[k] - r.t[k - 1];
        g += (r.y[k] - ym[k]) * psi[k] * h;
        hh += psi[k] * psi[k] * h;
      }
      if (hh > 0.0 && std::isfinite(g) && std::isfinite(hh)) *prop[j] = *gain[j] - gamma * g / hh;
    }
    proposal = limit_gains(current, proposal, settings.limits);
    rec.run(proposal, Move::mrac, gamma);
  }
  return rec.finish(StopReason::cycles);
}

}  // namespace uslc
