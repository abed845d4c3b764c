#pragma once
//! The runtime's PID: uslc::DiscretePid's law (control/pid.hpp) with the sample time given per
//! tick, in Scalar precision, header-only and free of exceptions for embedded builds. With a
//! constant dt it computes what DiscretePid computes (tested to 1e-12 in double).

#include <cmath>
#include <cstdint>
#include <limits>

namespace uslc::runtime {

template <class Scalar>
struct Gains {
  Scalar kp = 0;    //!< proportional gain
  Scalar ki = 0;    //!< integral gain [1/s]
  Scalar kd = 0;    //!< derivative gain [s]
  Scalar n = 100;   //!< derivative filter bandwidth N [rad/s] (not tuned)
  bool finite() const noexcept {
    return std::isfinite(kp) && std::isfinite(ki) && std::isfinite(kd) && std::isfinite(n);
  }
};

enum class AntiWindup : std::uint8_t { none, clamping, back_calculation };  //!< uslc::AntiWindup

template <class Scalar>
struct PidConfig {
  Gains<Scalar> gains;
  Scalar u_min = -std::numeric_limits<Scalar>::infinity();  //!< output lower limit
  Scalar u_max = std::numeric_limits<Scalar>::infinity();   //!< output upper limit
  Scalar setpoint_weight_p = 1;  //!< b in Kp (b r - y)
  Scalar setpoint_weight_d = 1;  //!< c in the D term on (c r - y)
  AntiWindup anti_windup = AntiWindup::clamping;
  Scalar tracking_gain = 0;  //!< back-calculation [1/s]; 0: sqrt(Ki/Kd), else Ki/Kp, else 0.1/dt
};

template <class Scalar>
class Pid {
 public:
  void configure(const PidConfig<Scalar>& c) noexcept {
    c_ = c;
    reset();
  }

  //! One sample of length dt > 0 (finite inputs; the caller checks): u limited to the range.
  Scalar update(Scalar r, Scalar y, Scalar dt) noexcept {
    const Gains<Scalar>& g = c_.gains;
    const Scalar e = r - y;
    const Scalar ed = c_.setpoint_weight_d * r - y;
    const Scalar v = filter_step(ed, g.n, dt);
    const Scalar u_unsat = g.kp * (c_.setpoint_weight_p * r - y) + integral_ + g.kd * v;
    if (!std::isfinite(u_unsat) || !std::isfinite(v)) return last_u_;
    const Scalar u = u_unsat < c_.u_min ? c_.u_min : (u_unsat > c_.u_max ? c_.u_max : u_unsat);
    const bool high = u_unsat > c_.u_max;
    const bool low = u_unsat < c_.u_min;
    Scalar next = integral_;
    if (g.ki != 0) {
      const Scalar inc = g.ki * e;
      switch (c_.anti_windup) {
        case AntiWindup::none:
          next += dt * inc;
          break;
        case AntiWindup::clamping:
          if (!((high && inc > 0) || (low && inc < 0))) next += dt * inc;
          break;
        case AntiWindup::back_calculation:
          next += dt * (inc + tracking_gain(g, dt) * (u - u_unsat));
          break;
      }
    }
    if (std::isfinite(next)) integral_ = next;
    derivative_ = v;
    last_ed_ = ed;
    last_r_ = r;
    last_y_ = y;
    last_u_ = u;
    last_dt_ = dt;
    saturated_ = high || low;
    started_ = true;
    return u;
  }

  //! Bumpless change (DiscretePid::set_gains): the I term absorbs the jump of P and D at the
  //! last inputs. False (nothing changed) for non-finite gains or N <= 0.
  bool set_gains(const Gains<Scalar>& g) noexcept {
    if (!g.finite() || !(g.n > 0)) return false;
    if (!started_) {
      c_.gains = g;
      return true;
    }
    const Scalar before = unsaturated(last_r_, last_y_);
    const Gains<Scalar> old = c_.gains;
    c_.gains = g;
    const Scalar after = unsaturated(last_r_, last_y_);
    const Scalar next = integral_ + (before - after);
    if (!std::isfinite(before) || !std::isfinite(after) || !std::isfinite(next)) {
      c_.gains = old;
      return false;
    }
    integral_ = next;
    return true;
  }

  //! Gain change for a revert in the middle of a transient (an aborted window): the integrator
  //! keeps its value and the D term keeps Kd x its filter state, so a derivative kick decays
  //! with the filter (1/N). The P term changes at once, a bump of (Kp_old - Kp) x (b r - y),
  //! bounded by the abort limits. Moving that jump into the integrator instead (bumpless) would
  //! charge it with (Kp_old - Kp) x A when the excitation has just been removed, an offset a
  //! slow integral mode keeps for minutes; the integrator's value is the loop's own estimate of
  //! the steady input and stays right for any gains.
  bool set_gains_in_transient(const Gains<Scalar>& g) noexcept {
    if (!g.finite() || !(g.n > 0)) return false;
    if (!started_) {
      c_.gains = g;
      return true;
    }
    const Scalar d = c_.gains.kd * derivative_;
    const Scalar v = g.kd != 0 ? d / g.kd : Scalar(0);
    const Scalar next = integral_ + (g.kd != 0 ? Scalar(0) : d);
    if (!std::isfinite(next) || !std::isfinite(v)) return false;
    c_.gains = g;
    integral_ = next;
    derivative_ = v;
    return true;
  }

  void reset() noexcept {
    integral_ = derivative_ = last_ed_ = last_r_ = last_y_ = last_u_ = 0;
    last_dt_ = 0;
    started_ = saturated_ = false;
  }

  const Gains<Scalar>& gains() const noexcept { return c_.gains; }
  const PidConfig<Scalar>& config() const noexcept { return c_; }
  Scalar last_output() const noexcept { return last_u_; }
  bool saturated() const noexcept { return saturated_; }
  Scalar integral() const noexcept { return integral_; }

 private:
  Scalar filter_step(Scalar ed, Scalar n, Scalar dt) const noexcept {
    return (derivative_ + n * (ed - last_ed_)) / (Scalar(1) + n * dt);
  }
  Scalar unsaturated(Scalar r, Scalar y) const noexcept {
    const Gains<Scalar>& g = c_.gains;
    const Scalar dt = last_dt_ > 0 ? last_dt_ : Scalar(1e-3);
    return g.kp * (c_.setpoint_weight_p * r - y) + integral_ +
           g.kd * filter_step(c_.setpoint_weight_d * r - y, g.n, dt);
  }
  Scalar tracking_gain(const Gains<Scalar>& g, Scalar dt) const noexcept {
    Scalar kt = c_.tracking_gain;
    if (!(kt > 0)) {
      if (g.kd != 0 && g.ki / g.kd > 0) kt = std::sqrt(g.ki / g.kd);
      else if (g.kp != 0 && g.ki / g.kp > 0) kt = g.ki / g.kp;
      else kt = Scalar(0.1) / dt;
    }
    return std::isfinite(kt) && kt < Scalar(1) / dt ? kt : Scalar(1) / dt;
  }

  PidConfig<Scalar> c_{};
  Scalar integral_ = 0, derivative_ = 0, last_ed_ = 0, last_r_ = 0, last_y_ = 0, last_u_ = 0;
  Scalar last_dt_ = 0;
  bool started_ = false, saturated_ = false;
};

}  // namespace uslc::runtime
