#include "uslc/experiment/step_experiment.hpp"

#include "uslc/control/relay.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <random>
#include <stdexcept>
#include <string>

namespace uslc {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

std::string num(double v) { return std::to_string(v); }

//! The sampled model must keep the DC gain of the continuous one (to 1e-4, the noise threshold
//! of metrics/noise.hpp: an error below it moves no indicator): a realization whose matrix
//! exponential lost accuracy would otherwise give a smooth, finite and wrong response
//! (1e20/(s+1e20) ended at 0.018 instead of 1). 1e-6 refused loops of ah-fopdt-t5 with a slow
//! integral pole, off by 1.8e-6, and stopped a tune.
DiscreteStateSpace accurate_zoh(const StateSpace& sys, double ts, const char* what) {
  DiscreteStateSpace sampled = discretize_zoh(sys, ts);
  constexpr double kTolerance = 1e-4;
  const double mismatch = zoh_dc_gain_mismatch(sys, sampled);
  if (mismatch > kTolerance) {
    char text[96];
    std::snprintf(text, sizeof text, "%.3g", mismatch);
    throw std::invalid_argument(
        std::string("experiment: the sampled ") + what + " loses accuracy at sample time " +
        num(sampled.ts) + " s (its DC gain is off by " + text +
        " relative): poles too many decades apart for double precision; rescale the plant's "
        "time or its coefficients");
  }
  return sampled;
}

int sample_count(const ExperimentSettings& s) {
  return static_cast<int>(std::llround(s.duration / s.sample_time)) + 1;
}

bool has_output_additions(const ExperimentSettings& s) {
  return s.noise_std > 0.0 || s.drift != 0.0 ||
         (s.disturbance != 0.0 && s.disturbance_time <= s.duration);
}

//! Everything that adds to the measured output, held over each sample: noise (white, or
//! coloured: AR(1), stationary from the first sample), drift and disturbance.
std::vector<double> output_additions(const ExperimentSettings& s, int samples) {
  std::vector<double> w(static_cast<std::size_t>(samples), 0.0);
  std::mt19937_64 rng(s.noise_seed);
  std::normal_distribution<double> noise(0.0, s.noise_std > 0.0 ? s.noise_std : 1.0);
  const double phi = s.noise_time > 0.0 ? std::exp(-s.sample_time / s.noise_time) : 0.0;
  const double innovation = std::sqrt(1.0 - phi * phi);
  double coloured = 0.0;
  for (int k = 0; k < samples; ++k) {
    const double t = k * s.sample_time;
    if (s.noise_std > 0.0) {
      coloured = k == 0 ? noise(rng) : phi * coloured + innovation * noise(rng);
      w[k] += coloured;
    }
    w[k] += s.drift * t;
    if (t >= s.disturbance_time - 1e-12 * s.sample_time) w[k] += s.disturbance;
  }
  return w;
}

//! y as a sensor of resolution quantum reads it (quantum 0: as it is).
double quantised(double y, double quantum) {
  return quantum > 0.0 ? quantum * std::nearbyint(y / quantum) : y;
}

double reference_at(const ExperimentSettings& s, int k) {
  return k * s.sample_time >= s.t0 - 1e-9 * s.sample_time ? s.amplitude : 0.0;
}

double actuator(const ExperimentSettings& s, double u) {
  return std::clamp(u, s.actuator_min, s.actuator_max);
}

bool has_actuator_limits(const ExperimentSettings& s) {
  return std::isfinite(s.actuator_min) || std::isfinite(s.actuator_max);
}

bool has_pid_limits(const PidSettings& p) {
  return std::isfinite(p.u_min) || std::isfinite(p.u_max);
}

//! Empties a response for reuse: its buffers keep their capacity.
void start_response(const ExperimentSettings& s, StepResponse& out) {
  for (auto* v : {&out.t, &out.r, &out.y, &out.u, &out.e}) v->clear();
  out.diverged = false;
  out.aborted = false;
  out.duration = s.duration;
  out.t0 = s.t0;
  out.amplitude = s.amplitude;
}

//! Records samples and watches for divergence.
class Recorder {
 public:
  Recorder(const ExperimentSettings& s, int samples, StepResponse& out) : s_(s), out_(out) {
    start_response(s, out_);
    for (auto* v : {&out_.t, &out_.r, &out_.y, &out_.u, &out_.e}) v->reserve(samples);
    limit_ = s.divergence_limit * std::max(1.0, std::abs(s.amplitude));
  }
  //! Returns false once the response diverged (the sample is still recorded).
  bool add(int k, double r, double y, double u) {
    out_.t.push_back(k * s_.sample_time);
    out_.r.push_back(r);
    out_.y.push_back(y);
    out_.u.push_back(u);
    out_.e.push_back(r - y);
    if (!std::isfinite(y) || std::abs(y) > limit_ || !std::isfinite(u)) {
      out_.diverged = true;
      return false;
    }
    return true;
  }

 private:
  const ExperimentSettings& s_;
  StepResponse& out_;
  double limit_;
};

//! The sampled closed loop x[k+1] = Phi x[k] + Gamma [r; w], with its outputs y and u, in a
//! flat column-major form. N > 0 fixes the state count at compile time so the products unroll:
//! this loop is the hot path of tuning and of the dataset.
struct SampledLoop {
  int n = 0;
  std::vector<double> phi, gr, gw, cy, cu;  //!< Phi column-major, Gamma columns, C rows
  double dyr = 0, dyw = 0, dur = 0, duw = 0;
};

//! N > 0: the state count, known at compile time; the model is copied into local arrays so the
//! compiler knows nothing aliases them and keeps them in registers. N = 0: any size.
template <int N>
#if defined(__x86_64__) && defined(__GNUC__) && !defined(__clang__) && !defined(__SANITIZE_ADDRESS__)
// Wider vectors where the CPU has them (chosen at load time); the same operations in the same
// order, so the results are identical on every x86-64 (no FMA contraction under -std=c++20).
__attribute__((target_clones("avx2", "default")))
#endif
int run_sampled_loop(const SampledLoop& m, const ExperimentSettings& s,
                     const std::vector<double>& w, StepResponse& out) {
  constexpr int kCap = N > 0 ? N : 1;
  const int n = N > 0 ? N : m.n;
  std::array<double, kCap * kCap> phi_local{};
  std::array<double, kCap> gr{}, gw{}, cy{}, cu{}, xa{}, xb{}, odd_local{};
  std::vector<double> dynamic;
  const double *phi, *pgr, *pgw, *pcy, *pcu;
  double *x, *next, *odd;
  if constexpr (N > 0) {
    std::copy(m.phi.begin(), m.phi.end(), phi_local.begin());
    std::copy(m.gr.begin(), m.gr.end(), gr.begin());
    std::copy(m.gw.begin(), m.gw.end(), gw.begin());
    std::copy(m.cy.begin(), m.cy.end(), cy.begin());
    std::copy(m.cu.begin(), m.cu.end(), cu.begin());
    phi = phi_local.data(), pgr = gr.data(), pgw = gw.data(), pcy = cy.data(), pcu = cu.data();
    x = xa.data(), next = xb.data(), odd = odd_local.data();
  } else {
    dynamic.assign(static_cast<std::size_t>(3 * n), 0.0);
    phi = m.phi.data(), pgr = m.gr.data(), pgw = m.gw.data(), pcy = m.cy.data(), pcu = m.cu.data();
    x = dynamic.data(), next = x + n, odd = x + 2 * n;
  }
  const int samples = static_cast<int>(out.t.size());
  const double limit = s.divergence_limit * std::max(1.0, std::abs(s.amplitude));
  const double ts = s.sample_time;
  const bool additions = !w.empty();
  double* ot = out.t.data();
  double* orr = out.r.data();
  double* oy = out.y.data();
  double* ou = out.u.data();
  double* oe = out.e.data();
  for (int k = 0; k < samples; ++k) {
    const double r = reference_at(s, k);
    const double wk = additions ? w[k] : 0.0;
    double y = m.dyr * r + m.dyw * wk, u = m.dur * r + m.duw * wk;
    for (int j = 0; j < n; ++j) {
      y += pcy[j] * x[j];
      u += pcu[j] * x[j];
    }
    ot[k] = k * ts;
    orr[k] = r;
    oy[k] = y;
    ou[k] = u;
    oe[k] = r - y;
    if (!(std::abs(y) <= limit) || !std::isfinite(u)) return k + 1;  // NaN fails the test too
    // Column by column, so the products over i vectorize; even and odd columns go to separate
    // accumulators to halve the dependency chain (no -ffast-math needed).
    for (int i = 0; i < n; ++i) {
      next[i] = pgr[i] * r;
      odd[i] = pgw[i] * wk;
    }
    int j = 0;
    for (; j + 1 < n; j += 2) {
      const double x0 = x[j], x1 = x[j + 1];
      const double* ca = phi + j * n;
      const double* cb = ca + n;
      for (int i = 0; i < n; ++i) {
        next[i] += ca[i] * x0;
        odd[i] += cb[i] * x1;
      }
    }
    if (j < n)
      for (int i = 0; i < n; ++i) next[i] += phi[j * n + i] * x[j];
    for (int i = 0; i < n; ++i) next[i] += odd[i];
    std::swap(x, next);
  }
  return samples;
}

//! Exact sampled simulation of the continuous closed loop (LTI plant, no delay, no limits).
void simulate_exact_closed_loop(const StateSpace& plant, const PidSettings& pid,
                                const ExperimentSettings& s, StepResponse& out) {
  const StateSpace loop = closed_loop_state_space(plant, pid);
  const DiscreteStateSpace d = accurate_zoh(loop, s.sample_time, "closed loop");
  const int n = loop.states();
  const int samples = sample_count(s);
  const bool additions = has_output_additions(s);
  const std::vector<double> w = additions ? output_additions(s, samples) : std::vector<double>{};

  SampledLoop m;
  m.n = n;
  m.phi.resize(static_cast<std::size_t>(n) * n);
  for (auto* v : {&m.gr, &m.gw, &m.cy, &m.cu}) v->resize(n);
  for (int i = 0; i < n; ++i) {
    for (int j = 0; j < n; ++j) m.phi[j * n + i] = d.phi(i, j);
    m.gr[i] = d.gamma0(i, 0);
    m.gw[i] = d.gamma0(i, 1);
    m.cy[i] = d.c(0, i);
    m.cu[i] = d.c(1, i);
  }
  m.dyr = d.d(0, 0), m.dyw = d.d(0, 1), m.dur = d.d(1, 0), m.duw = d.d(1, 1);

  start_response(s, out);
  for (auto* v : {&out.t, &out.r, &out.y, &out.u, &out.e}) v->resize(samples);
  int used = 0;
  switch (n) {
    case 1: used = run_sampled_loop<1>(m, s, w, out); break;
    case 2: used = run_sampled_loop<2>(m, s, w, out); break;
    case 3: used = run_sampled_loop<3>(m, s, w, out); break;
    case 4: used = run_sampled_loop<4>(m, s, w, out); break;
    case 5: used = run_sampled_loop<5>(m, s, w, out); break;
    case 6: used = run_sampled_loop<6>(m, s, w, out); break;
    case 7: used = run_sampled_loop<7>(m, s, w, out); break;
    case 8: used = run_sampled_loop<8>(m, s, w, out); break;
    default: used = run_sampled_loop<0>(m, s, w, out); break;
  }
  if (used < samples) {
    out.diverged = true;
    for (auto* v : {&out.t, &out.r, &out.y, &out.u, &out.e}) v->resize(used);
  }
}

//! A sampled LTI plant with exact fractional input delay, driven sample by sample.
class SampledLtiPlant {
 public:
  //! `samples`: the experiment's length. The input history is a ring of at most that many
  //! samples (an input older than the experiment is 0): a delay of 1e8 samples on a window of
  //! 2,000 took minutes and 800 MB when the history was shifted by one each sample.
  SampledLtiPlant(const StateSpace& plant, double ts, int samples)
      : d_(accurate_zoh(plant, ts, "plant")),
        fractional_(d_.fractional_delay > 0.0),
        x_(Eigen::VectorXd::Zero(plant.states())),
        next_(Eigen::VectorXd::Zero(plant.states())),
        history_(std::min<std::size_t>(static_cast<std::size_t>(d_.delay_samples),
                                       static_cast<std::size_t>(samples)) + 2,
                 0.0) {}

  //! Output at the current sample; u_now is needed only for a biproper plant without delay.
  double output(double u_now) const {
    double y = d_.c.row(0).dot(x_);
    if (d_.d(0, 0) != 0.0) y += d_.d(0, 0) * (d_.delay_samples == 0 && !fractional_ ? u_now : delayed(fractional_ ? 1 : 0));
    return y;
  }
  bool feedthrough() const { return d_.d(0, 0) != 0.0 && d_.delay_samples == 0 && !fractional_; }

  //! Applies u over [t_k, t_k+1).
  void advance(double u) {
    newest_ = newest_ + 1 == history_.size() ? 0 : newest_ + 1;
    history_[newest_] = u;
    // Into a second buffer: x_ = phi x_ + ... would allocate a temporary every sample.
    next_.noalias() = d_.phi * x_;
    next_ += d_.gamma0.col(0) * delayed(0) + d_.gamma1.col(0) * delayed(1);
    x_.swap(next_);
  }

 private:
  //! u[k - delay_samples - extra]: 0 before the experiment's first input.
  double delayed(int extra) const {
    const auto back = static_cast<std::size_t>(d_.delay_samples + extra);
    if (back >= history_.size()) return 0.0;
    return history_[newest_ >= back ? newest_ - back : newest_ + history_.size() - back];
  }

  DiscreteStateSpace d_;
  bool fractional_;
  Eigen::VectorXd x_, next_;
  std::vector<double> history_;  //!< a ring of the inputs: history_[newest_] = u[k - 1]
  std::size_t newest_ = 0;
};

//! The controller of a sampled loop: the digital PID, or the relay of a relay test.
class SampledController {
 public:
  SampledController(const PidSettings& pid, const ExperimentSettings& s)
      : pid_(pid, s.sample_time), relay_(s.relay_amplitude, s.relay_hysteresis),
        is_relay_(s.relay_amplitude > 0.0) {}
  double update(double r, double y) { return is_relay_ ? relay_.update(r, y) : pid_.update(r, y); }

 private:
  DiscretePid pid_;
  Relay relay_;
  bool is_relay_;
};

void simulate_sampled_lti(const StateSpace& plant, const PidSettings& pid,
                          const ExperimentSettings& s, StepResponse& out) {
  const int samples = sample_count(s);
  SampledLtiPlant sampled(plant, s.sample_time, samples);
  const std::vector<double> w = output_additions(s, samples);
  SampledController controller(pid, s);
  Recorder rec(s, samples, out);
  for (int k = 0; k < samples; ++k) {
    const double r = reference_at(s, k);
    double u = 0.0, y = 0.0;
    if (s.open_loop) {
      u = actuator(s, r);
      y = quantised(sampled.output(u) + w[k], s.quantum);
    } else {
      y = quantised(sampled.output(0.0) + w[k], s.quantum);
      u = actuator(s, controller.update(r, y));
    }
    if (!rec.add(k, r, y, u)) break;
    sampled.advance(u);
  }
}

//! An LTI plant seen as an ODE, for loops that are not LTI (limits, delay).
class LtiOdePlant final : public ContinuousPlant {
 public:
  explicit LtiOdePlant(const StateSpace& ss) : ss_(ss) {}
  int states() const override { return ss_.states(); }
  void derivative(const double* x, double u, double, double* dxdt) override {
    const int n = ss_.states();
    for (int i = 0; i < n; ++i) {
      double acc = ss_.b(i, 0) * u;
      for (int j = 0; j < n; ++j) acc += ss_.a(i, j) * x[j];
      dxdt[i] = acc;
    }
  }
  double output(const double* x, double) override {
    double y = 0.0;
    for (int j = 0; j < ss_.states(); ++j) y += ss_.c(0, j) * x[j];
    return y;
  }
  std::vector<double> initial_state() const override {
    return std::vector<double>(static_cast<std::size_t>(ss_.states()), 0.0);
  }
  std::unique_ptr<ContinuousPlant> clone() const override {
    return std::make_unique<LtiOdePlant>(*this);
  }
  std::string describe() const override { return "state space"; }

 private:
  StateSpace ss_;
};

//! The continuous PID around a plant as one ODE: state [plant states, I term, filter state].
//! Within each sample r and w are held; a delayed plant input is read from the stored history
//! of u, kept as a piecewise-linear function over sub-steps (jumps at sample instants exact).
class ContinuousLoop final : public ContinuousPlant {
 public:
  ContinuousLoop(std::unique_ptr<ContinuousPlant> plant, const PidSettings& pid,
                 const ExperimentSettings& s, double delay, double substep)
      : plant_(std::move(plant)), pid_(pid), s_(s), delay_(delay), substep_(substep) {
    np_ = plant_->states();
    dx_.resize(static_cast<std::size_t>(np_));
    const auto& g = pid_.gains;
    tracking_ = pid_.tracking_gain;
    if (tracking_ == 0.0) {
      tracking_ = (g.kd > 0.0 && g.ki > 0.0) ? std::sqrt(g.ki / g.kd)
                  : (g.kp > 0.0)             ? g.ki / g.kp
                                             : 1.0;
    }
  }
  int states() const override { return np_ + 2; }
  std::vector<double> initial_state() const override {
    auto z = plant_->initial_state();
    z.push_back(0.0);
    z.push_back(0.0);
    return z;
  }
  std::unique_ptr<ContinuousPlant> clone() const override {
    throw std::logic_error("ContinuousLoop is not cloned");
  }
  std::string describe() const override { return "closed loop"; }

  void hold(double r, double w) {
    r_ = r;
    w_ = w;
  }

  //! Measured output at state z.
  double output(const double* z, double t) override { return plant_->output(z, t) + w_; }

  //! Controller output (after the PID limits) and its unlimited value at state z.
  std::pair<double, double> control(const double* z, double y) const {
    const auto& g = pid_.gains;
    const double ed = pid_.setpoint_weight_d * r_ - y;
    const double unsat = g.kp * (pid_.setpoint_weight_p * r_ - y) + z[np_] +
                         (g.kd != 0.0 ? g.kd * g.n * (ed - g.n * z[np_ + 1]) : 0.0);
    return {std::clamp(unsat, pid_.u_min, pid_.u_max), unsat};
  }

  //! The plant input at time t.
  double plant_input(double t, double u_now) const {
    if (delay_ <= 0.0) return actuator(s_, u_now);
    const double tau = t - delay_;
    if (tau < 0.0) return actuator(s_, 0.0);
    auto j = static_cast<std::size_t>(tau / substep_);
    if (j >= history_.size()) j = history_.size() - 1;  // only by rounding at the newest edge
    const auto& seg = history_[j];
    const double f = std::clamp((tau - j * substep_) / substep_, 0.0, 1.0);
    return actuator(s_, seg.first + f * (seg.second - seg.first));
  }

  void derivative(const double* z, double, double t, double* dz) override {
    const double y = output(z, t);
    const auto [u, unsat] = control(z, y);
    plant_->derivative(z, plant_input(t, u), t, dx_.data());
    for (int i = 0; i < np_; ++i) dz[i] = dx_[i];
    const auto& g = pid_.gains;
    const double e = r_ - y;
    double di = g.ki * e;
    switch (pid_.anti_windup) {
      case AntiWindup::none:
        break;
      case AntiWindup::clamping:
        if (integration_frozen_) di = 0.0;
        break;
      case AntiWindup::back_calculation:
        di += tracking_ * (u - unsat);
        break;
    }
    dz[np_] = di;
    dz[np_ + 1] = g.kd != 0.0 ? -g.n * z[np_ + 1] + (pid_.setpoint_weight_d * r_ - y) : 0.0;
  }

  //! Clamping anti-windup: whether the integrator stops over the next sub-step, decided at its
  //! start (state z at time t). Switching inside the ODE's right-hand side would make it
  //! discontinuous: where the error pushes the output back onto the limit from both sides (a
  //! sliding mode), the step-size control then shrinks the step without end.
  void decide_windup(const double* z, double t) {
    if (pid_.anti_windup != AntiWindup::clamping) return;
    const double y = output(z, t);
    const double unsat = control(z, y).second;
    const double di = pid_.gains.ki * (r_ - y);
    integration_frozen_ = (unsat > pid_.u_max && di > 0.0) || (unsat < pid_.u_min && di < 0.0);
  }

  //! Stores u at the start and end of the sub-step just integrated.
  void record_segment(double u_start, double u_end) { history_.emplace_back(u_start, u_end); }

 private:
  std::unique_ptr<ContinuousPlant> plant_;
  PidSettings pid_;
  const ExperimentSettings& s_;
  double delay_, substep_;
  int np_ = 0;
  double tracking_ = 1.0;
  double r_ = 0.0, w_ = 0.0;
  bool integration_frozen_ = false;
  std::vector<double> dx_;
  std::vector<std::pair<double, double>> history_;
};

void simulate_ode_closed_loop(std::unique_ptr<ContinuousPlant> plant, double delay,
                              const PidSettings& pid, const ExperimentSettings& s,
                              StepResponse& out) {
  const double ts = s.sample_time;
  // Sub-steps: at most half the delay and a quarter sample, so the stored u is linear within
  // each and the delayed input is always in the past.
  const int sub = delay > 0.0 ? std::max(4, static_cast<int>(std::ceil(2.0 * ts / delay))) : 1;
  const double h = ts / sub;
  ContinuousLoop loop(std::move(plant), pid, s, delay, h);
  std::vector<double> z = loop.initial_state();
  const int samples = sample_count(s);
  const std::vector<double> w = output_additions(s, samples);
  Recorder rec(s, samples, out);
  for (int k = 0; k < samples; ++k) {
    const double r = reference_at(s, k);
    const double t = k * ts;
    loop.hold(r, w[k]);
    if (s.quantum > 0.0) {  // the sample's rounding error, held with the noise
      const double measured = loop.output(z.data(), t);
      loop.hold(r, w[k] + quantised(measured, s.quantum) - measured);
    }
    const double y = loop.output(z.data(), t);
    const double u = loop.control(z.data(), y).first;
    if (!rec.add(k, r, y, actuator(s, u))) break;
    if (k + 1 == samples) break;
    bool finite = true;
    for (int j = 0; j < sub && finite; ++j) {
      const double ta = t + j * h, tb = t + (j + 1) * h;
      const double ua = loop.control(z.data(), loop.output(z.data(), ta)).first;
      loop.decide_windup(z.data(), ta);
      finite = integrate_held_input(loop, z, 0.0, ta, tb, s.tolerance);
      const double ub = loop.control(z.data(), loop.output(z.data(), tb)).first;
      if (delay > 0.0) loop.record_segment(ua, ub);
    }
    if (!finite) {
      rec.add(k + 1, reference_at(s, k + 1), std::numeric_limits<double>::quiet_NaN(), 0.0);
      break;
    }
  }
}

void simulate_nonlinear_sampled(std::unique_ptr<ContinuousPlant> plant,
                                const PidSettings& pid, const ExperimentSettings& s,
                                StepResponse& out) {
  std::vector<double> x = plant->initial_state();
  const int samples = sample_count(s);
  const std::vector<double> w = output_additions(s, samples);
  SampledController controller(pid, s);
  Recorder rec(s, samples, out);
  for (int k = 0; k < samples; ++k) {
    const double t = k * s.sample_time;
    const double r = reference_at(s, k);
    const double y = quantised(plant->output(x.data(), t) + w[k], s.quantum);
    const double u = actuator(s, s.open_loop ? r : controller.update(r, y));
    if (!rec.add(k, r, y, u)) break;
    if (k + 1 < samples &&
        !integrate_held_input(*plant, x, u, t, t + s.sample_time, s.tolerance)) {
      rec.add(k + 1, reference_at(s, k + 1), std::numeric_limits<double>::quiet_NaN(), u);
      break;
    }
  }
}

}  // namespace

void ExperimentSettings::validate() const {
  auto require = [](bool ok, const std::string& what) {
    if (!ok) throw std::invalid_argument("experiment: " + what);
  };
  require(std::isfinite(amplitude), "amplitude must be finite, got " + num(amplitude));
  require(std::isfinite(sample_time) && sample_time > 0.0,
          "sample time must be finite and > 0, got " + num(sample_time));
  require(std::isfinite(duration) && duration > 0.0,
          "duration must be finite and > 0, got " + num(duration));
  require(duration / sample_time <= 5e7,
          "duration / sample time gives more than 5e7 samples");
  require(duration >= sample_time, "duration must be at least one sample time");
  require(std::isfinite(t0) && t0 >= 0.0 && t0 < duration,
          "step time t0 must be in [0, duration), got " + num(t0));
  const double steps = t0 / sample_time;
  require(std::abs(steps - std::round(steps)) <= 1e-9 * std::max(1.0, steps),
          "step time t0 must be a multiple of the sample time, got " + num(t0));
  require(std::isfinite(noise_std) && noise_std >= 0.0,
          "noise std must be finite and >= 0, got " + num(noise_std));
  require(std::isfinite(noise_time) && noise_time >= 0.0,
          "noise time must be finite and >= 0, got " + num(noise_time));
  require(std::isfinite(drift), "drift must be finite, got " + num(drift));
  require(std::isfinite(quantum) && quantum >= 0.0, "quantum must be finite and >= 0, got " + num(quantum));
  require(std::isfinite(disturbance), "disturbance must be finite");
  require(!std::isnan(disturbance_time), "disturbance time must not be NaN");
  require(!std::isnan(actuator_min) && !std::isnan(actuator_max) && actuator_min <= actuator_max,
          "actuator limits need min <= max");
  require(divergence_limit > 0.0, "divergence limit must be > 0");
  require(std::isfinite(relay_amplitude) && relay_amplitude >= 0.0,
          "relay amplitude must be finite and >= 0, got " + num(relay_amplitude));
  require(std::isfinite(relay_hysteresis) && relay_hysteresis >= 0.0,
          "relay hysteresis must be finite and >= 0, got " + num(relay_hysteresis));
  require(!(open_loop && relay_amplitude > 0.0), "a relay test is a closed loop: not open_loop");
}

StateSpace closed_loop_state_space(const StateSpace& plant, const PidSettings& pid) {
  plant.validate();
  if (plant.inputs() != 1 || plant.outputs() != 1)
    throw std::invalid_argument("closed loop: the plant must have one input and one output");
  if (plant.d(0, 0) != 0.0)
    throw std::invalid_argument("closed loop: the plant must be strictly proper");
  if (plant.delay != 0.0)
    throw std::invalid_argument("closed loop: a delayed plant is not a finite-order LTI loop");
  const StateSpace c = pid_state_space(pid);  // inputs [r, y]
  const int np = plant.states(), nc = c.states(), n = np + nc;
  // u = Cc xc + Dr r + Dy (Cp xp + w);  xp' = Ap xp + Bp u;  xc' = Ac xc + Br r + By (Cp xp + w)
  const double dr = c.d(0, 0), dy = c.d(0, 1);
  StateSpace loop;
  loop.a = Eigen::MatrixXd::Zero(n, n);
  loop.b = Eigen::MatrixXd::Zero(n, 2);
  loop.c = Eigen::MatrixXd::Zero(2, n);
  loop.d = Eigen::MatrixXd::Zero(2, 2);
  loop.a.topLeftCorner(np, np) = plant.a + plant.b * dy * plant.c;
  loop.b.block(0, 0, np, 1) = plant.b * dr;
  loop.b.block(0, 1, np, 1) = plant.b * dy;
  if (nc > 0) {
    loop.a.topRightCorner(np, nc) = plant.b * c.c;
    loop.a.bottomLeftCorner(nc, np) = c.b.col(1) * plant.c;
    loop.a.bottomRightCorner(nc, nc) = c.a;
    loop.b.block(np, 0, nc, 1) = c.b.col(0);
    loop.b.block(np, 1, nc, 1) = c.b.col(1);
    loop.c.block(1, np, 1, nc) = c.c;
  }
  loop.c.block(0, 0, 1, np) = plant.c;
  loop.d(0, 1) = 1.0;
  loop.c.block(1, 0, 1, np) = dy * plant.c;
  loop.d(1, 0) = dr;
  loop.d(1, 1) = dy;
  return loop;
}

void run_step_experiment(const Plant& plant, const PidSettings& pid, const ExperimentSettings& s,
                         StepResponse& out) {
  s.validate();
  pid.validate();
  if (plant.is_lti()) {
    const StateSpace& ss = plant.lti();
    if (!s.open_loop && ss.d(0, 0) != 0.0)
      throw std::invalid_argument(
          "experiment: a closed loop needs a strictly proper plant (deg num < deg den)");
    if (s.open_loop || s.mode == ControllerMode::discrete || s.relay_amplitude > 0.0)
      return simulate_sampled_lti(ss, pid, s, out);
    if (ss.delay == 0.0 && !has_actuator_limits(s) && !has_pid_limits(pid) && s.quantum == 0.0)
      return simulate_exact_closed_loop(ss, pid, s, out);
    StateSpace undelayed = ss;
    undelayed.delay = 0.0;
    return simulate_ode_closed_loop(std::make_unique<LtiOdePlant>(undelayed), ss.delay, pid, s, out);
  }
  if (s.open_loop || s.mode == ControllerMode::discrete || s.relay_amplitude > 0.0)
    return simulate_nonlinear_sampled(plant.make_nonlinear(), pid, s, out);
  simulate_ode_closed_loop(plant.make_nonlinear(), 0.0, pid, s, out);
}

StepResponse run_step_experiment(const Plant& plant, const PidSettings& pid,
                                 const ExperimentSettings& s) {
  StepResponse out;
  run_step_experiment(plant, pid, s, out);
  return out;
}

std::optional<double> known_steady_state(const Plant& plant, const PidSettings& pid,
                                         const ExperimentSettings& s) {
  if (!plant.is_lti() || s.mode != ControllerMode::continuous || s.relay_amplitude > 0.0)
    return std::nullopt;  // a relay test has no final value: it oscillates
  const double nan = std::numeric_limits<double>::quiet_NaN();
  if (s.open_loop) {
    const auto g = plant.dc_gain();
    if (!g) return std::nullopt;
    if (plant.lti().states() == 0) return *g * s.amplitude;  // a static gain: no poles
    const Eigen::VectorXcd poles = plant.lti().a.eigenvalues();
    for (const auto& p : poles)
      if (p.real() >= 0.0) return nan;  // no finite final value
    return *g * s.amplitude;
  }
  StateSpace plant_ss = plant.lti();
  plant_ss.delay = 0.0;  // the delay does not change the final value
  const StateSpace loop = closed_loop_state_space(plant_ss, pid);
  if (plant.delay() > 0.0) return std::nullopt;  // stability is not decided by these poles
  const Eigen::VectorXcd poles = loop.a.eigenvalues();
  for (const auto& p : poles)
    if (p.real() >= 0.0) return nan;
  const Eigen::MatrixXd dc = loop.d - loop.c * loop.a.fullPivLu().solve(loop.b);
  return dc(0, 0) * s.amplitude;
}

}  // namespace uslc
