#pragma once
//! What one window's indicators mean to the learning loop, in Scalar precision and without
//! exceptions: the cost J of eq. (4)-(5) (uslc::paper_cost), the policy's 12 features
//! (uslc::compute_features), the target test (uslc::target_met), the gain limits
//! (uslc::limit_gains) and the move to the next candidate (Algorithm 1 as uslc::tune takes it).
//! The host tests check each against its metrics/, policy/, safety/ and tuning/ original.

#include <cmath>
#include <cstdint>

#include "uslc/runtime/pid.hpp"
#include "uslc/runtime/policy_view.hpp"
#include "uslc/runtime/streaming_step_analyzer.hpp"

namespace uslc::runtime {

enum class IndicatorSet : std::uint8_t { paper, standard };  //!< uslc::IndicatorSet
enum class CostScale : std::uint8_t { absolute, relative };  //!< uslc::CostScale

template <class Scalar>
struct CostDefinition {
  IndicatorSet indicators = IndicatorSet::paper;
  CostScale scale = CostScale::absolute;
  //! Target [phi_sigma, phi_e, phi_tr, phi_tt] (uslc::PaperTarget).
  Scalar target_overshoot = Scalar(0.0055), target_error = Scalar(0.01);
  Scalar target_rise = Scalar(0.034), target_settle = Scalar(0.021);
  Scalar a = Scalar(0.6), b = Scalar(0.3), c = Scalar(0.2), d = Scalar(0.3);  //!< weights
};

//! uslc::kDivergedPenalty.
template <class Scalar>
inline constexpr Scalar kPenalty = Scalar(1e6);

//! The four indicators the cost sees (tuner.cpp's cost_indicators); NaN = not reached.
template <class Scalar>
struct CostIndicators {
  Scalar overshoot, error, rise, settle;
};

template <class Scalar>
CostIndicators<Scalar> cost_indicators(const WindowIndicators<Scalar>& w,
                                       IndicatorSet set) noexcept {
  if (set == IndicatorSet::paper)
    return {w.paper_overshoot, w.paper_error, w.paper_rise, w.paper_settle95};
  return {w.overshoot / Scalar(100), w.paper_error, w.rise_time, w.settling_time};
}

//! J (uslc::paper_cost) with window = the experiment window after t0, amplitude = y*.
template <class Scalar>
Scalar cost(const CostIndicators<Scalar>& p, const CostDefinition<Scalar>& c, Scalar window,
            Scalar amplitude) noexcept {
  const auto capped = [](Scalar v) {
    const Scalar a = std::abs(v);
    return a < kPenalty<Scalar> ? a : kPenalty<Scalar>;
  };
  const Scalar tr = std::isfinite(p.rise) ? p.rise : window;
  const Scalar tt = std::isfinite(p.settle) ? p.settle : window;
  Scalar ds = c.target_overshoot - p.overshoot, de, dtr, dtt;
  if (c.scale == CostScale::absolute) {
    de = c.target_error - p.error;
    dtr = c.target_rise - tr;
    dtt = c.target_settle - tt;
  } else {
    de = c.target_error - p.error / amplitude;
    dtr = Scalar(1) - tr / c.target_rise;
    dtt = Scalar(1) - tt / c.target_settle;
  }
  ds = capped(ds);
  de = capped(de);
  dtr = capped(dtr);
  dtt = capped(dtt);
  return std::sqrt(c.a * ds * ds + c.b * de * de + c.c * dtr * dtr + c.d * dtt * dtt);
}

//! The noise's standard error in J (uslc::tuning_cost_std): each indicator moved by its own
//! (the paper's standard errors, for either indicator set, as the tuner), the changes in J
//! added in quadrature. 0 for a window read without noise.
template <class Scalar>
Scalar cost_std(const WindowIndicators<Scalar>& w, IndicatorSet set,
                const CostDefinition<Scalar>& c, Scalar window, Scalar amplitude) noexcept {
  const CostIndicators<Scalar> p = cost_indicators(w, set);
  const Scalar j = cost(p, c, window, amplitude);
  Scalar variance = 0;
  const auto moved = [&](CostIndicators<Scalar> q) {
    const Scalar d = cost(q, c, window, amplitude) - j;
    variance += d * d;
  };
  if (w.paper_overshoot_std > 0) moved({p.overshoot + w.paper_overshoot_std, p.error, p.rise, p.settle});
  if (w.paper_error_std > 0) moved({p.overshoot, p.error + w.paper_error_std, p.rise, p.settle});
  if (std::isfinite(p.rise) && w.paper_rise_std > 0)
    moved({p.overshoot, p.error, p.rise + w.paper_rise_std, p.settle});
  if (std::isfinite(p.settle) && w.paper_settle95_std > 0)
    moved({p.overshoot, p.error, p.rise, p.settle + w.paper_settle95_std});
  return std::sqrt(variance);
}

//! uslc::target_met.
template <class Scalar>
bool target_met(const CostIndicators<Scalar>& p, const CostDefinition<Scalar>& c,
                Scalar amplitude) noexcept {
  return std::isfinite(p.overshoot) && p.overshoot <= c.target_overshoot &&
         std::abs(p.error / amplitude) <= std::abs(c.target_error) && std::isfinite(p.rise) &&
         p.rise <= c.target_rise && std::isfinite(p.settle) && p.settle <= c.target_settle;
}

namespace detail {
inline constexpr double kLogLimit = 12.0;
template <class Scalar>
Scalar clamp_or(Scalar v, Scalar lo, Scalar hi, Scalar if_nan) noexcept {
  if (std::isnan(v)) return if_nan;
  return v < lo ? lo : (v > hi ? hi : v);
}
template <class Scalar>
Scalar log_ratio(Scalar a, Scalar b) noexcept {
  const Scalar lim = Scalar(kLogLimit);
  if (!(b > 0)) return 0;
  if (std::isnan(a) || a <= 0) return -lim;
  return clamp_or(std::log(a / b), -lim, lim, lim);
}
}  // namespace detail

//! The kFeatures features (uslc::compute_features) of a window's indicators. target_rise/settle set
//! the time scale, window the not-reached time, amplitude the step.
template <class Scalar>
void features(const WindowIndicators<Scalar>& e, bool diverged, const Gains<Scalar>& g,
              const CostDefinition<Scalar>& c, Scalar window, Scalar amplitude,
              Scalar* out) noexcept {
  using detail::clamp_or;
  using detail::log_ratio;
  const Scalar lim = Scalar(detail::kLogLimit);
  const Scalar t_star = c.target_settle > 0 ? c.target_settle : Scalar(1);
  const Scalar win = window > 0 ? window : Scalar(1);
  const Scalar amp = std::abs(amplitude) > 0 ? std::abs(amplitude) : Scalar(1);
  const auto time_or_window = [&](Scalar t) { return std::isfinite(t) ? t : win; };
  out[0] = diverged ? Scalar(5) : clamp_or(e.paper_overshoot, Scalar(-1), Scalar(5), Scalar(5));
  out[1] = diverged ? Scalar(-5)
                    : clamp_or(e.paper_error / amplitude, Scalar(-5), Scalar(5), Scalar(-5));
  out[2] = log_ratio(time_or_window(e.paper_rise), c.target_rise);
  out[3] = log_ratio(time_or_window(e.paper_settle95), c.target_settle);
  out[4] = diverged ? Scalar(5) : clamp_or(e.overshoot / Scalar(100), Scalar(0), Scalar(5), Scalar(5));
  const Scalar settling = std::isfinite(e.settling_time) ? e.settling_time : win;
  out[5] = diverged ? log_ratio(win, t_star) : log_ratio(settling, t_star);
  out[6] = diverged ? Scalar(5) : clamp_or(e.undershoot / Scalar(100), Scalar(0), Scalar(5), Scalar(5));
  out[7] = diverged ? lim : log_ratio(e.iae, amp * t_star);
  out[8] = g.ki > 0 && g.kp > 0 ? log_ratio(g.kp / g.ki, t_star) : lim;
  out[9] = g.kd > 0 && g.kp > 0 ? log_ratio(g.kd / g.kp, t_star) : -lim;
  out[10] = log_ratio(g.n * t_star, Scalar(1));
  out[11] = diverged ? Scalar(1) : Scalar(0);
  // Response shape (u measured from its value before the step).
  const bool has_u = e.has_u && (e.u_variation > 0 || e.u_final != 0);
  const Scalar kp_r = std::abs(g.kp) * amp;
  out[12] = diverged || !has_u            ? Scalar(0)
            : std::abs(e.u_final) > 0     ? log_ratio(kp_r, std::abs(e.u_final))
                                          : lim;
  out[13] = diverged ? lim : log_ratio(e.y_variation, amp);
  out[14] = diverged ? lim : (has_u ? log_ratio(e.u_variation, kp_r) : Scalar(0));
  out[15] = diverged ? log_ratio(win, t_star)
                     : log_ratio(std::isfinite(e.peak_time) ? e.peak_time : win, t_star);
  out[16] = diverged ? Scalar(2)
                     : Scalar(e.error_sign_changes < 20 ? e.error_sign_changes : 20) / Scalar(10);
}

//! Absolute bounds and per-update change limits (uslc::GainLimits).
template <class Scalar>
struct GainBounds {
  Gains<Scalar> min{Scalar(1e-9), 0, 0, 0};  //!< n is neither tuned nor bounded
  Gains<Scalar> max{Scalar(1e9), Scalar(1e9), Scalar(1e9), 0};
  Scalar max_change_factor = 4;      //!< per update each gain moves at most x/÷ this
  Scalar min_absolute_step = Scalar(1e-6);  //!< a zero gain may grow to this first
  bool valid() const noexcept {
    const auto ok = [](Scalar lo, Scalar hi) {
      return std::isfinite(lo) && std::isfinite(hi) && lo >= 0 && lo <= hi;
    };
    return ok(min.kp, max.kp) && ok(min.ki, max.ki) && ok(min.kd, max.kd) &&
           max_change_factor > 1 && std::isfinite(max_change_factor) && min_absolute_step > 0 &&
           std::isfinite(min_absolute_step);
  }
  bool contains(const Gains<Scalar>& g) const noexcept {
    const auto in = [](Scalar v, Scalar lo, Scalar hi) { return std::isfinite(v) && v >= lo && v <= hi; };
    return in(g.kp, min.kp, max.kp) && in(g.ki, min.ki, max.ki) && in(g.kd, min.kd, max.kd);
  }
};

namespace detail {
template <class Scalar>
Scalar limit_one(Scalar current, Scalar proposal, Scalar lo, Scalar hi, Scalar f,
                 Scalar s) noexcept {
  const auto mn = [](Scalar a, Scalar b) { return a < b ? a : b; };
  const auto mx = [](Scalar a, Scalar b) { return a > b ? a : b; };
  const auto clamp = [&](Scalar v, Scalar l, Scalar h) { return v < l ? l : (v > h ? h : v); };
  if (!std::isfinite(proposal)) proposal = current;
  const Scalar base = mx(std::abs(current), s);
  const Scalar up = current >= 0 ? mx(current * f, base) : current / f;
  const Scalar down = current > 0 ? current / f : current - base * (f - 1);
  return clamp(clamp(proposal, mn(down, up), mx(down, up)), lo, hi);
}
}  // namespace detail

//! uslc::limit_gains: the proposal clamped to the bounds and the change limit; n kept.
template <class Scalar>
Gains<Scalar> limit_gains(const Gains<Scalar>& cur, const Gains<Scalar>& prop,
                          const GainBounds<Scalar>& l) noexcept {
  Gains<Scalar> out = cur;
  const Scalar f = l.max_change_factor, s = l.min_absolute_step;
  out.kp = detail::limit_one(cur.kp, prop.kp, l.min.kp, l.max.kp, f, s);
  out.ki = detail::limit_one(cur.ki, prop.ki, l.min.ki, l.max.ki, f, s);
  out.kd = detail::limit_one(cur.kd, prop.kd, l.min.kd, l.max.kd, f, s);
  return out;
}

//! The candidate a fraction `step` of the way from the best gains to the policy's K*.
template <class Scalar>
Gains<Scalar> move(const Gains<Scalar>& best, const Scalar* d, Scalar step, LabelSpace labels,
                   Scalar alpha) noexcept {
  Gains<Scalar> out = best;
  Scalar* k[3] = {&out.kp, &out.ki, &out.kd};
  const Scalar b[3] = {best.kp, best.ki, best.kd};
  for (int i = 0; i < 3; ++i) {
    if (labels == LabelSpace::log_gain) {
      *k[i] = b[i] > 0 ? b[i] * std::exp(step * d[i]) : b[i];
    } else {
      const Scalar target = d[i] + alpha * b[i];
      *k[i] = b[i] + step * (target - b[i]);
    }
  }
  return out;
}

}  // namespace uslc::runtime
