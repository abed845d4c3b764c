#pragma once
//! Parallel PID with filtered derivative: C(s) = Kp + Ki/s + Kd*N*s/(s+N)
//! (MATLAB pid(Kp,Ki,Kd,1/N)), as a continuous state space or a discrete controller.

#include <complex>
#include <limits>

#include "uslc/plant/state_space.hpp"

namespace uslc {

struct PidGains {
  double kp = 0.0;   //!< proportional gain
  double ki = 0.0;   //!< integral gain [1/s]
  double kd = 0.0;   //!< derivative gain [s]
  double n = 100.0;  //!< derivative filter bandwidth N [rad/s]
};

enum class AntiWindup {
  none,             //!< integrate always
  clamping,         //!< stop integrating while saturated and the error pushes further out
  back_calculation  //!< bleed the integrator by tracking_gain * (u_sat - u)
};

struct PidSettings {
  PidGains gains;
  double u_min = -std::numeric_limits<double>::infinity();  //!< output lower limit
  double u_max = std::numeric_limits<double>::infinity();   //!< output upper limit
  double setpoint_weight_p = 1.0;                           //!< b in P term Kp*(b*r - y)
  double setpoint_weight_d = 1.0;                           //!< c in D term on (c*r - y)
  AntiWindup anti_windup = AntiWindup::clamping;
  //! Back-calculation gain [1/s]; 0 picks sqrt(Ki/Kd), else Ki/Kp, else 0.1/ts. Used up to 1/ts.
  double tracking_gain = 0.0;
  //! Throws std::invalid_argument naming the bad value (non-finite gains or setpoint weights,
  //! N <= 0, u_min > u_max, a NaN limit, u_min = +inf or u_max = -inf, tracking gain < 0 or inf).
  void validate() const;
};

//! Continuous PID as a state space with inputs [r, y] and output u (no limits), minimal: the
//! integral of e is a state only if Ki != 0, the derivative filter state xf (xf' = -N xf + c r - y)
//! only if Kd != 0, in that order; with neither it has 0 states and u = D [r, y]. Throws
//! std::invalid_argument on invalid settings.
StateSpace pid_state_space(const PidSettings& settings);

//! C(jw) of the PID with its derivative filter N (the feedback path).
std::complex<double> frequency_response(const PidGains& gains, double w) noexcept;

//! C / C_r at w [rad/s]: the feedback path C = Kp + Ki/s + Kd N s/(s + N) over the reference
//! path C_r = Kp b + Ki/s + Kd N c s/(s + N), at s = jw (continuous) or, for the DiscretePid at
//! sample time h, at z = e^{jwh} (forward-Euler I, backward-Euler filtered D). With setpoint
//! weights b, c != 1 it turns what a step response shows into S (metrics/sensitivity.hpp).
std::complex<double> feedback_over_reference_path(const PidSettings& settings, double w, double h,
                                                  bool discrete) noexcept;

//! Digital PID at sample time ts: u = Kp (b r - y) + I + Kd v, limited to [u_min, u_max].
//! Integral: forward Euler on Ki*e after the output; I is stored as the I term (Ki already in it),
//! so a change of Ki alone does not make u jump. Derivative: backward Euler on N*s/(s+N) applied to
//! c r - y (stable and free of ringing for every N*ts). Back-calculation tracking gain: the
//! setting, or if 0 sqrt(Ki/Kd), else Ki/Kp, else 0.1/ts; at most 1/ts. With Ki = 0, I is frozen.
class DiscretePid {
 public:
  //! Throws std::invalid_argument on invalid settings or ts not finite and positive.
  DiscretePid(const PidSettings& settings, double ts);

  //! One sample: u[k] from r[k] and y[k], limited to [u_min, u_max]. A non-finite r or y leaves
  //! the state untouched and returns the last output.
  double update(double r, double y) noexcept;

  //! Bumpless gain change: the integral absorbs the jump of the P and D terms, so the next update
  //! at the last inputs gives the same unsaturated u as it would have with the old gains (the
  //! filter state is kept). Non-finite or invalid gains (N <= 0) are ignored and false is returned.
  bool set_gains(const PidGains& gains) noexcept;

  //! The loop at rest at r = y = 0 (as after construction): a step seen by the next update
  //! kicks the derivative, as the continuous controller does.
  void reset() noexcept;

  //! Engage on a running loop at (r, y): zero I and D, and the next update at the same (r, y)
  //! has no derivative kick.
  void reset_at(double r, double y) noexcept;

  const PidGains& gains() const noexcept { return settings_.gains; }
  double last_output() const noexcept { return last_u_; }
  bool saturated() const noexcept { return saturated_; }
  double integral() const noexcept { return integral_; }  //!< the I term [output units]

 private:
  //! The output before limiting that the next update would give at (r, y), state unchanged.
  double unsaturated_output(double r, double y) const noexcept;
  //! The derivative filter state v after one step with input ed and bandwidth n.
  double filter_step(double ed, double n) const noexcept;
  double tracking_gain_for(const PidGains& gains) const noexcept;

  PidSettings settings_;
  double ts_;
  double tracking_gain_ = 0.0;  //!< back-calculation gain in use [1/s]
  double integral_ = 0.0;       //!< I term
  double derivative_ = 0.0;     //!< filtered derivative of (c*r - y)
  double last_ed_ = 0.0;
  double last_r_ = 0.0, last_y_ = 0.0, last_u_ = 0.0;
  bool started_ = false;
  bool saturated_ = false;
};

}  // namespace uslc
