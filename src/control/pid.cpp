#include "uslc/control/pid.hpp"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <stdexcept>
#include <string>
#include <string_view>

namespace uslc {
namespace {

//! Shortest round-trip text of a double ("-1", "0.1", "inf", "nan").
std::string to_text(double value) {
  char buffer[64];
  const auto result = std::to_chars(buffer, buffer + sizeof(buffer), value);
  return std::string(buffer, result.ptr);
}

[[noreturn]] void fail(std::string_view what, double value) {
  throw std::invalid_argument("PID: " + std::string(what) + ", got " + to_text(value));
}

void require_finite(std::string_view name, double value) {
  if (!std::isfinite(value)) fail(std::string(name) + " must be finite", value);
}

bool gains_valid(const PidGains& g) noexcept {
  return std::isfinite(g.kp) && std::isfinite(g.ki) && std::isfinite(g.kd) && std::isfinite(g.n) &&
         g.n > 0.0;
}

//! The PID's path with setpoint weights b, c at s = jw (continuous) or z = e^{jwh} (discrete).
std::complex<double> pid_path(const PidGains& g, double b, double c, double w, double h,
                              bool discrete) noexcept {
  if (!discrete) {
    const std::complex<double> s(0.0, w);
    return g.kp * b + g.ki / s + g.kd * g.n * c * s / (s + g.n);
  }
  const std::complex<double> zinv = std::polar(1.0, -w * h);
  return g.kp * b + g.ki * h * zinv / (1.0 - zinv) +
         g.kd * g.n * c * (1.0 - zinv) / (1.0 + g.n * h - zinv);
}

}  // namespace

std::complex<double> frequency_response(const PidGains& gains, double w) noexcept {
  return pid_path(gains, 1.0, 1.0, w, 0.0, false);
}

std::complex<double> feedback_over_reference_path(const PidSettings& settings, double w, double h,
                                                  bool discrete) noexcept {
  const PidGains& g = settings.gains;
  return pid_path(g, 1.0, 1.0, w, h, discrete) /
         pid_path(g, settings.setpoint_weight_p, settings.setpoint_weight_d, w, h, discrete);
}

void PidSettings::validate() const {
  require_finite("Kp", gains.kp);
  require_finite("Ki", gains.ki);
  require_finite("Kd", gains.kd);
  if (!std::isfinite(gains.n) || !(gains.n > 0.0)) fail("N must be finite and > 0", gains.n);
  // NaN limits fail the comparisons below as well.
  if (std::isnan(u_min) || u_min == std::numeric_limits<double>::infinity())
    fail("u_min must be a number below +inf", u_min);
  if (std::isnan(u_max) || u_max == -std::numeric_limits<double>::infinity())
    fail("u_max must be a number above -inf", u_max);
  if (!(u_min <= u_max)) {
    throw std::invalid_argument("PID: u_min must be <= u_max, got u_min = " + to_text(u_min) +
                                ", u_max = " + to_text(u_max));
  }
  require_finite("setpoint_weight_p (b)", setpoint_weight_p);
  require_finite("setpoint_weight_d (c)", setpoint_weight_d);
  if (!std::isfinite(tracking_gain) || !(tracking_gain >= 0.0))
    fail("tracking_gain must be finite and >= 0", tracking_gain);
}

StateSpace pid_state_space(const PidSettings& settings) {
  settings.validate();
  const PidGains& g = settings.gains;
  const double b = settings.setpoint_weight_p;
  const double c = settings.setpoint_weight_d;
  const bool has_integral = g.ki != 0.0;
  const bool has_filter = g.kd != 0.0;
  const int n = int{has_integral} + int{has_filter};

  StateSpace sys;
  sys.a = Eigen::MatrixXd::Zero(n, n);
  sys.b = Eigen::MatrixXd::Zero(n, 2);
  sys.c = Eigen::MatrixXd::Zero(1, n);
  sys.d = Eigen::MatrixXd::Zero(1, 2);
  sys.delay = 0.0;

  // Proportional term Kp (b r - y) goes straight through.
  sys.d(0, 0) = g.kp * b;
  sys.d(0, 1) = -g.kp;

  int k = 0;
  if (has_integral) {  // xi' = r - y, I = Ki xi
    sys.b(k, 0) = 1.0;
    sys.b(k, 1) = -1.0;
    sys.c(0, k) = g.ki;
    ++k;
  }
  if (has_filter) {
    // xf' = -N xf + ed, D = Kd N (ed - N xf): that is Kd N s/(s+N) applied to ed = c r - y.
    sys.a(k, k) = -g.n;
    sys.b(k, 0) = c;
    sys.b(k, 1) = -1.0;
    sys.c(0, k) = -g.kd * g.n * g.n;
    sys.d(0, 0) += g.kd * g.n * c;
    sys.d(0, 1) -= g.kd * g.n;
  }
  return sys;
}

DiscretePid::DiscretePid(const PidSettings& settings, double ts) : settings_(settings), ts_(ts) {
  settings_.validate();
  if (!std::isfinite(ts) || !(ts > 0.0)) {
    throw std::invalid_argument("DiscretePid: ts must be finite and > 0, got " + to_text(ts));
  }
  tracking_gain_ = tracking_gain_for(settings_.gains);
}

double DiscretePid::tracking_gain_for(const PidGains& g) const noexcept {
  double kt = settings_.tracking_gain;
  if (!(kt > 0.0)) {
    // Astrom-Hagglund: Tt = sqrt(Ti Td) = sqrt(Kd/Ki), or Tt = Ti = Kp/Ki without derivative.
    if (g.kd != 0.0 && g.ki / g.kd > 0.0) {
      kt = std::sqrt(g.ki / g.kd);
    } else if (g.kp != 0.0 && g.ki / g.kp > 0.0) {
      kt = g.ki / g.kp;
    } else {
      kt = 0.1 / ts_;
    }
  }
  // The correction ts kt (u_sat - u) is a discrete loop of gain ts kt on the integrator: above 1
  // it overshoots, above 2 it diverges. 1/ts removes the excess in one sample.
  return std::isfinite(kt) ? std::min(kt, 1.0 / ts_) : 1.0 / ts_;
}

double DiscretePid::filter_step(double ed, double n) const noexcept {
  return (derivative_ + n * (ed - last_ed_)) / (1.0 + n * ts_);
}

double DiscretePid::unsaturated_output(double r, double y) const noexcept {
  const PidGains& g = settings_.gains;
  const double ed = settings_.setpoint_weight_d * r - y;
  return g.kp * (settings_.setpoint_weight_p * r - y) + integral_ + g.kd * filter_step(ed, g.n);
}

double DiscretePid::update(double r, double y) noexcept {
  if (!std::isfinite(r) || !std::isfinite(y)) return last_u_;

  const PidGains& g = settings_.gains;
  const double e = r - y;
  const double ed = settings_.setpoint_weight_d * r - y;
  const double v = filter_step(ed, g.n);
  const double u_unsat = g.kp * (settings_.setpoint_weight_p * r - y) + integral_ + g.kd * v;
  // Only overflow of huge but finite values can get here; keep the last good state then.
  if (!std::isfinite(u_unsat) || !std::isfinite(v)) return last_u_;

  const double u = std::clamp(u_unsat, settings_.u_min, settings_.u_max);
  const bool high = u_unsat > settings_.u_max;
  const bool low = u_unsat < settings_.u_min;

  // Integrate after the output (forward Euler): u[k] uses I[k], which holds e up to k - 1.
  double next_integral = integral_;
  if (g.ki != 0.0) {  // Ki = 0 freezes I (it may hold a bumpless offset)
    const double increment = g.ki * e;
    switch (settings_.anti_windup) {
      case AntiWindup::none:
        next_integral += ts_ * increment;
        break;
      case AntiWindup::clamping:
        if (!((high && increment > 0.0) || (low && increment < 0.0))) {
          next_integral += ts_ * increment;
        }
        break;
      case AntiWindup::back_calculation:
        next_integral += ts_ * (increment + tracking_gain_ * (u - u_unsat));
        break;
    }
  }
  if (std::isfinite(next_integral)) integral_ = next_integral;

  derivative_ = v;
  last_ed_ = ed;
  last_r_ = r;
  last_y_ = y;
  last_u_ = u;
  saturated_ = high || low;
  started_ = true;
  return u;
}

bool DiscretePid::set_gains(const PidGains& gains) noexcept {
  if (!gains_valid(gains)) return false;
  const double kt = tracking_gain_for(gains);
  if (!started_) {  // no output yet, nothing to keep continuous
    settings_.gains = gains;
    tracking_gain_ = kt;
    return true;
  }
  // Keep the output the next sample would give at the last inputs: the I term takes up the change
  // of the P and D terms. Same filter state, new Kp, Kd and N.
  const double before = unsaturated_output(last_r_, last_y_);
  const PidGains old = settings_.gains;
  settings_.gains = gains;
  const double after = unsaturated_output(last_r_, last_y_);
  const double next_integral = integral_ + (before - after);
  if (!std::isfinite(before) || !std::isfinite(after) || !std::isfinite(next_integral)) {
    settings_.gains = old;
    return false;
  }
  integral_ = next_integral;
  tracking_gain_ = kt;
  return true;
}

void DiscretePid::reset() noexcept {
  integral_ = 0.0;
  derivative_ = 0.0;
  last_ed_ = 0.0;
  last_r_ = 0.0;
  last_y_ = 0.0;
  last_u_ = 0.0;
  started_ = false;
  saturated_ = false;
}

void DiscretePid::reset_at(double r, double y) noexcept {
  reset();
  if (!std::isfinite(r) || !std::isfinite(y)) return;
  last_ed_ = settings_.setpoint_weight_d * r - y;
  last_r_ = r;
  last_y_ = y;
}

}  // namespace uslc
