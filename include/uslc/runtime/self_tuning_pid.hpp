#pragma once
//! SelfTuningPid: a PID that learns its gains inside a running control loop (the paper's
//! Section 3.3 real-time reconstruction, Algorithm 1 streamed): while tuning it adds step
//! excitations to the caller's setpoint, measures each step window with the streaming analyzer,
//! runs the policy at the end of the window and moves to the next candidate bumplessly, under
//! autotuner-style safety rules. Header-only, no exceptions, no RTTI, no allocation: the caller
//! provides the buffers (Workspace). See docs/RUNTIME.md for the rules, defaults and status codes.

#include <cmath>
#include <cstdint>
#include <limits>

#include "uslc/runtime/learning.hpp"
#include "uslc/runtime/nelder_mead.hpp"
#include "uslc/runtime/pid.hpp"
#include "uslc/runtime/policy_view.hpp"
#include "uslc/runtime/streaming_step_analyzer.hpp"
#include "uslc/safety/experiment_bounds.hpp"
#include "uslc/search/log_box.hpp"
#include "uslc/search/probe_rule.hpp"

namespace uslc::runtime {

//! Where the runtime is; readable every tick.
enum class Status : std::uint8_t {
  idle,       //!< plain PID with the committed gains; no excitation
  waiting,    //!< tuning: letting the loop rest, analysing the last window, waiting for calm
  exciting,   //!< tuning: a learning window is open (setpoint + amplitude)
  verifying,  //!< tuning: the verification window of the best gains is open
  paused,     //!< tuning paused by the caller: best gains so far, no excitation
  done,       //!< learned and verified: the best gains run; commit() or revert()
  failed      //!< gave up (failure()): the committed gains run
};

//! What happened on the last tick.
enum class Event : std::uint8_t {
  none,
  window_started,
  window_completed,
  window_aborted,       //!< see last_abort(); the last good gains are back
  candidate_accepted,   //!< the window's gains became the best so far
  candidate_rejected,   //!< worse or unsafe: the best gains are back
  learning_stopped,     //!< a stop rule fired (stop_reason()); verification follows
  verified,             //!< status is now done
  verification_failed,  //!< status is now failed
  committed,
  reverted
};

enum class AbortReason : std::uint8_t {
  none,
  bad_input,         //!< NaN or infinite setpoint or measurement
  bad_timing,        //!< dt not finite, <= 0, or above max_dt_factor x sample_time
  error_limit,       //!< |r - y| above abort_error
  rate_limit,        //!< |dy/dt| above abort_rate
  saturation,        //!< output at its limit for longer than saturation_time
  output_bound,      //!< y outside [y_min, y_max] for bound_persistence ticks
  effort_bound,      //!< |u| above the effort bound for bound_persistence ticks
  overshoot_bound,   //!< y past the setpoint by more than the overshoot bound, as long
  setpoint_changed,  //!< the caller's setpoint moved during the window (pilot input)
  paused             //!< pause() or abort() during a window
};
inline constexpr int kAbortReasons = 11;

enum class StopReason : std::uint8_t { none, threshold, target, stalled, cycles };

enum class Failure : std::uint8_t {
  none,
  initial_unsafe,      //!< the initial gains' first window hit a safety limit
  not_calm,            //!< the loop did not become calm within calm_timeout
  too_many_aborts,     //!< more than max_aborts windows aborted in one session
  verification_failed  //!< the best gains did not reproduce their cost, or hit a limit
};

enum class SetupError : std::uint8_t {
  ok,
  sample_time,   //!< not finite and > 0
  amplitude,     //!< zero or not finite
  window,        //!< not finite and > 0, or rest_time < 0
  pid,           //!< gains not finite, N <= 0, limits inverted or NaN, bad weights/tracking gain
  cost,          //!< target or weights not finite, a weight < 0, a target time <= 0
  learning,      //!< a learning parameter outside its range (as uslc::TunerSettings::validate)
  bounds,        //!< gain bounds invalid (as uslc::GainLimits::validate)
  safety,        //!< a safety threshold not positive or not finite
  policy,        //!< the policy view is not a valid 12 -> 3 network
  workspace      //!< buffers missing or too small for the window / network
};

//! One line per SetupError, for messages.
inline const char* to_string(SetupError e) noexcept {
  switch (e) {
    case SetupError::ok: return "ok";
    case SetupError::sample_time: return "sample_time must be finite and > 0";
    case SetupError::amplitude: return "amplitude must be finite and non-zero";
    case SetupError::window: return "window must be finite and > 0 and rest_time finite and >= 0";
    case SetupError::pid: return "pid: gains must be finite, n > 0, u_min <= u_max, weights finite, tracking_gain >= 0";
    case SetupError::cost: return "cost: targets finite, target times > 0, weights finite and >= 0";
    case SetupError::learning: return "learning: a parameter is outside its range (see TunerSettings)";
    case SetupError::bounds: return "bounds: need finite 0 <= min <= max, max_change_factor > 1, min_absolute_step > 0";
    case SetupError::safety: return "safety: every threshold and time must be finite and > 0 (max_overshoot, max_abs_u >= 0; y_min < y_max; bound_persistence in [1, 1000])";
    case SetupError::policy: return "policy: not a valid 12 -> 3 network with finite parameters";
    case SetupError::workspace: return "workspace: buffers missing or smaller than required_capacity() / 2 x widest layer";
  }
  return "?";
}

inline const char* to_string(Status s) noexcept {
  switch (s) {
    case Status::idle: return "idle";
    case Status::waiting: return "waiting";
    case Status::exciting: return "exciting";
    case Status::verifying: return "verifying";
    case Status::paused: return "paused";
    case Status::done: return "done";
    case Status::failed: return "failed";
  }
  return "?";
}

inline const char* to_string(AbortReason r) noexcept {
  switch (r) {
    case AbortReason::none: return "none";
    case AbortReason::bad_input: return "bad_input";
    case AbortReason::bad_timing: return "bad_timing";
    case AbortReason::error_limit: return "error_limit";
    case AbortReason::rate_limit: return "rate_limit";
    case AbortReason::saturation: return "saturation";
    case AbortReason::output_bound: return "output_bound";
    case AbortReason::effort_bound: return "effort_bound";
    case AbortReason::overshoot_bound: return "overshoot_bound";
    case AbortReason::setpoint_changed: return "setpoint_changed";
    case AbortReason::paused: return "paused";
  }
  return "?";
}

//! The safety rules. Levels are relative to |amplitude| (A): error [A], rate [A/s].
template <class Scalar>
struct Safety {
  Scalar calm_error = Scalar(0.01);     //!< calm: |filtered r - y| <= this [A]
  Scalar calm_rate = Scalar(1);         //!< calm: |filtered dy/dt| <= this [A/s]
  Scalar calm_time = Scalar(0.2);       //!< calm this long before a window starts [s]
  //! Give up (committed gains) when the loop is not calm this long after a rest [s]; 0: 60 windows.
  Scalar calm_timeout = 0;
  //! A window counts only if it has settled or is converging at its end: the deviation from the
  //! final value over the tail (this fraction of the window) is at most tail_decay times that of
  //! the stretch before it, or within tail_band. A sustained or growing oscillation (a marginal
  //! or unstable loop) fails; monotone creep passes (its ratio is at most 0.5).
  Scalar tail_fraction = Scalar(0.25);
  Scalar tail_decay = Scalar(0.6);
  Scalar tail_band = Scalar(0.05);      //!< [A]
  Scalar rate_filter_time = Scalar(0.02);  //!< low-pass time constant of error and rate [s]
  //! Time constant of the running measurement-noise estimate [s] (the mean square third
  //! difference of y / 20). The calm test widens by 4, the rate abort by 6 standard deviations
  //! of what that noise leaves in the filtered error and rate, the settled test's tail band by
  //! 6: noise alone never aborts a window or keeps the loop from calm (issue 20); noise-free,
  //! all are as set. The window's indicators read through the noise (noise_reading).
  Scalar noise_time = Scalar(2);
  Scalar abort_error = Scalar(2);       //!< abort when |r - y| exceeds this [A]
  Scalar abort_rate = 0;                //!< abort when |dy/dt| exceeds this [A/s]; 0: 20/target_rise
  Scalar saturation_time = Scalar(0.1); //!< abort when the output stays at a limit this long [s]
  // The tuner's safety constraints and defaults (uslc::SafetyConstraints, safety/experiment_bounds.hpp).
  //! Largest overshoot past the setpoint in a window, a fraction of the step; 0: max(the first
  //! window's standard overshoot, 0.3). A completed window whose standard overshoot is above it
  //! is unsafe (rejected) too.
  Scalar max_overshoot = 0;
  Scalar y_min = -std::numeric_limits<Scalar>::infinity();  //!< output bounds (absolute) [y]
  Scalar y_max = std::numeric_limits<Scalar>::infinity();
  //! Largest |u|; 0: the PID's limits where both are finite, else 10 x the first window's peak |u|.
  Scalar max_abs_u = 0;
  int bound_persistence = kDefaultBoundPersistence;  //!< ticks in a row past a bound to abort
  Scalar setpoint_tolerance = Scalar(0.01);  //!< the caller's setpoint may move this much [A]
  Scalar max_dt_factor = 5;             //!< dt above this x sample_time is a timing fault
  //! Windows aborted per session before giving up: faults and the emergency limits above, not
  //! the bounds of learning below (those reject the candidate, and learning goes on).
  int max_aborts = 10;
  bool verify = true;                   //!< run the best gains once more before done
  //! The verification passes when its cost <= max(best cost x (1 + this), threshold).
  Scalar verify_tolerance = Scalar(0.25);
  bool auto_commit = false;             //!< commit after verification without the caller
};

//! What follows the policy's failed line search (uslc::TunerSettings::Refinement).
enum class Refinement : std::uint8_t {
  nelder_mead,  //!< Nelder–Mead over ln K from the best, restarted from it with twice the step
  probes        //!< one gain at a time up and down by explore_scale (uslc::ProbeRule, as the tuner's)
};

//! Algorithm 1's parameters (uslc::TunerSettings, the same names and defaults).
template <class Scalar>
struct Learning {
  CostDefinition<Scalar> cost;
  int max_cycles = 100;
  Scalar threshold = Scalar(0.01);
  bool stop_when_target_met = true;
  Scalar alpha = Scalar(0.1);
  Scalar initial_step = 1;
  Scalar step_growth = Scalar(1.5);
  Scalar step_shrink = Scalar(0.5);
  Scalar min_step = Scalar(1.0 / 256);
  bool explore = true;
  Scalar explore_below = Scalar(1.0 / 8);
  Scalar explore_scale = Scalar(0.5);
  Scalar min_explore_scale = Scalar(0.01);
  //! Nelder–Mead: first step explore_scale (ln K), converged below min_explore_scale, then
  //! restarted from the best with the step doubled, refine_restarts times; then stalled.
  Refinement refinement = Refinement::nelder_mead;
  int refine_restarts = 3;
  GainBounds<Scalar> bounds;
};

template <class Scalar>
struct Settings {
  PidConfig<Scalar> pid;               //!< initial (committed) gains and the PID's other settings
  Scalar sample_time = Scalar(1e-3);   //!< nominal tick [s]: sizes the buffers, checks dt
  Scalar amplitude = 1;                //!< excitation step on the setpoint [output units]
  Scalar window = 1;                   //!< one step window [s] (the offline experiment's duration)
  //! Rest after each window before the next [s]; 0: two windows. The previous steps' slow modes
  //! are still decaying when the next window starts: after one window a mode of time constant
  //! window keeps e^-1 (1 - e^-1) = 23 % of its amplitude, after two 9 % (docs/RUNTIME.md).
  Scalar rest_time = 0;
  //! Measure a window's response from the loop's filtered output at its start (true) rather
  //! than from the setpoint: the offset of modes slower than the window drops out. From rest
  //! both are the same.
  bool measure_from_output = true;
  Learning<Scalar> learning;
  Safety<Scalar> safety;
  StandardLevels<Scalar> levels;       //!< standard indicators' band and rise levels
  int analysis_samples_per_tick = 64;  //!< work bound of the end-of-window pass
};

//! The caller's storage: capacity samples of t, y and u, and the policy's workspace.
template <class Scalar>
struct Workspace {
  Scalar* t = nullptr;
  Scalar* y = nullptr;
  Scalar* u = nullptr;
  int capacity = 0;
  Scalar* policy = nullptr;
  int policy_size = 0;  //!< >= 2 x the widest layer
};

//! Storage as members, for static allocation on a microcontroller.
template <class Scalar, int Capacity, int MaxWidth>
struct StaticWorkspace {
  Scalar t[Capacity];
  Scalar y[Capacity];
  Scalar u[Capacity];
  Scalar policy[2 * MaxWidth];
  Workspace<Scalar> view() noexcept { return {t, y, u, Capacity, policy, 2 * MaxWidth}; }
};

struct Counters {
  std::uint32_t ticks = 0;
  std::uint32_t bad_inputs = 0;        //!< ticks with a NaN/inf setpoint or measurement (output held)
  std::uint32_t bad_timings = 0;       //!< ticks with an invalid dt (output held)
  std::uint32_t windows_started = 0;
  std::uint32_t windows_completed = 0;
  std::uint32_t windows_aborted = 0;
  std::uint32_t aborts[kAbortReasons] = {};  //!< per AbortReason
  std::uint32_t cycles = 0;            //!< learning windows evaluated (Algorithm 1's cycles)
  std::uint32_t accepted = 0;
  std::uint32_t rejected = 0;
  std::uint32_t unsettled = 0;         //!< windows rejected: still oscillating at their end
  std::uint32_t over_bound = 0;        //!< windows rejected: standard overshoot above the bound
  std::uint32_t policy_queries = 0;
  std::uint32_t reverts = 0;           //!< returns to the last good gains
  std::uint32_t refinements = 0;       //!< Nelder–Mead starts (the first and each restart)
  std::uint32_t refine_windows = 0;    //!< windows whose gains the Nelder–Mead chose
  std::uint32_t probe_windows = 0;     //!< windows whose gains a probe chose (Refinement::probes)
};

template <class Scalar>
class SelfTuningPid {
 public:
  //! Window buffer size needed for settings (dt jitter margin included).
  static int required_capacity(const Settings<Scalar>& s) noexcept {
    if (!(s.window > 0) || !(s.sample_time > 0)) return 0;
    const Scalar n = s.window / s.sample_time;  // Scalar: no soft double on a float-only FPU
    if (!(n < Scalar(1e8))) return 0;
    return static_cast<int>(n * Scalar(1.02)) + 3;
  }

  //! Validates everything and prepares the loop (the committed gains from s.pid). O(policy).
  SetupError setup(const Settings<Scalar>& s, const PolicyView<Scalar>& policy,
                   const Workspace<Scalar>& w) noexcept {
    const SetupError e = validate(s, policy, w);
    if (e != SetupError::ok) return e;
    s_ = s;
    policy_ = policy;
    abort_rate_ = s.safety.abort_rate > 0 ? s.safety.abort_rate
                                          : Scalar(20) / s.learning.cost.target_rise;
    rest_time_ = s.rest_time > 0 ? s.rest_time : Scalar(2) * s.window;
    calm_timeout_ = s.safety.calm_timeout > 0 ? s.safety.calm_timeout : Scalar(60) * s.window;
    analyzer_.attach(w.t, w.y, w.capacity, w.u);
    eval_.attach(&policy_, w.policy);
    pid_.configure(s.pid);
    committed_ = best_ = candidate_ = s.pid.gains;
    status_ = Status::idle;
    counters_ = Counters{};
    event_ = Event::none;
    abort_ = AbortReason::none;
    failure_ = Failure::none;
    stop_ = StopReason::none;
    ready_ = true;
    y_prev_valid_ = false;
    ef_ = rate_ = 0;
    noise_ = NoiseFloor{};
    return SetupError::ok;
  }

  //! One tick: the control output for (setpoint, measurement) after dt seconds. noexcept,
  //! allocation-free, bounded work (analysis_samples_per_tick samples or one network layer).
  //! A NaN/inf input or an invalid dt holds the last output.
  Scalar update(Scalar setpoint, Scalar measurement, Scalar dt) noexcept {
    ++counters_.ticks;
    event_ = Event::none;
    const bool window_open = status_ == Status::exciting || status_ == Status::verifying;
    if (!std::isfinite(setpoint) || !std::isfinite(measurement)) {
      ++counters_.bad_inputs;
      y_prev_valid_ = false;
      fault(window_open, AbortReason::bad_input);
      return pid_.last_output();
    }
    if (!std::isfinite(dt) || !(dt > 0) || dt > s_.safety.max_dt_factor * s_.sample_time) {
      ++counters_.bad_timings;
      fault(window_open, AbortReason::bad_timing);
      return pid_.last_output();
    }

    // Filtered error and rate: the calm test and the rate limit.
    const Scalar a = dt / (s_.safety.rate_filter_time + dt);
    const Scalar raw_rate = y_prev_valid_ ? (measurement - y_prev_) / dt : Scalar(0);
    y_prev_ = measurement;
    y_prev_valid_ = true;
    rate_ += a * (raw_rate - rate_);
    noise_.add(measurement, dt / (s_.safety.noise_time + dt), Scalar(0.1) * std::abs(s_.amplitude));
    noise_.floors(a, dt, std::abs(s_.amplitude));

    const Scalar r = setpoint + offset_;
    const Scalar u = pid_.update(r, measurement, dt);
    const Scalar e = r - measurement;
    ef_ += a * (e - ef_);
    sat_for_ = pid_.saturated() ? sat_for_ + dt : Scalar(0);
    const Scalar amp = std::abs(s_.amplitude);

    switch (status_) {
      case Status::exciting:
      case Status::verifying: {
        if (std::abs(setpoint - base_) > s_.safety.setpoint_tolerance * amp) {
          abort_window(AbortReason::setpoint_changed);
        } else if (const AbortReason x = excursion(e, measurement, u, true); x != AbortReason::none) {
          abort_window(x);
        } else {
          analyzer_.add(t_, measurement - y_base_, u - u_base_);
          peak_abs_u_ = std::abs(u) > peak_abs_u_ ? std::abs(u) : peak_abs_u_;
          t_ += dt;
          if (t_ - dt + Scalar(0.5) * dt >= s_.window || analyzer_.size() >= analyzer_.capacity())
            close_window();
        }
        break;
      }
      case Status::waiting: {
        if (judging_) {
          // The last window's candidate still runs: an excursion rejects it at once.
          if (const AbortReason x = excursion(e, measurement, u, false); x != AbortReason::none) {
            candidate_unsafe(x);
            break;
          }
        }
        if (!ready_) analyse();
        if (status_ != Status::waiting) break;  // stopped, verified or failed
        rest_for_ += dt;
        waited_ += dt;
        calm_for_ = calm(e) ? calm_for_ + dt : Scalar(0);
        if (ready_ && waited_ >= rest_time_ + calm_timeout_) {
          fail(Failure::not_calm);
          break;
        }
        if (ready_ && rest_for_ >= rest_time_ && calm_for_ >= s_.safety.calm_time) open_window(setpoint);
        break;
      }
      default:
        break;
    }
    return u;
  }

  //! Starts a tuning session from the committed gains (from idle, done or failed). False if
  //! tuning is already running.
  bool start() noexcept {
    if (tuning()) return false;
    pid_.set_gains(committed_);
    best_ = candidate_ = committed_;
    best_cost_ = std::numeric_limits<Scalar>::infinity();
    best_cost_std_ = 0;
    have_best_ = false;
    step_ = s_.learning.initial_step;
    exploring_ = false;
    refining_ = false;
    restarts_ = 0;
    probes_ = ProbeRule<Scalar>(s_.learning.explore_scale);
    episode_ = 0;
    session_aborts_ = 0;
    reset_bounds();
    prediction_valid_ = false;
    verifying_ = false;
    failure_ = Failure::none;
    stop_ = StopReason::none;
    abort_ = AbortReason::none;
    ready_ = true;
    judging_ = false;
    enter_waiting();
    return true;
  }

  //! Pilot input: discards an open window, runs the best gains so far, no excitation.
  void pause() noexcept {
    if (status_ == Status::exciting || status_ == Status::verifying) abort_window(AbortReason::paused);
    if (status_ == Status::waiting) {
      if (judging_) candidate_discarded();
      status_ = Status::paused;
    }
  }
  //! Back to tuning after pause(): waits for calm first.
  void resume() noexcept {
    if (status_ == Status::paused) enter_waiting();
  }
  //! Stops tuning at once and reverts to the committed gains (status idle).
  void abort() noexcept {
    if (status_ == Status::exciting || status_ == Status::verifying) abort_window(AbortReason::paused);
    revert();
  }
  //! In done: the best gains become the committed gains (status idle). False otherwise.
  bool commit() noexcept {
    if (status_ != Status::done) return false;
    committed_ = best_;
    status_ = Status::idle;
    event_ = Event::committed;
    return true;
  }
  //! Any time: the committed gains run again, tuning stops (status idle).
  void revert() noexcept {
    if (status_ == Status::exciting || status_ == Status::verifying) offset_ = 0;
    pid_.set_gains(committed_);
    status_ = Status::idle;
    offset_ = 0;
    ready_ = true;
    judging_ = false;
    verifying_ = false;
    event_ = Event::reverted;
  }

  Status status() const noexcept { return status_; }
  Event last_event() const noexcept { return event_; }
  AbortReason last_abort() const noexcept { return abort_; }
  Failure failure() const noexcept { return failure_; }
  StopReason stop_reason() const noexcept { return stop_; }
  const Counters& counters() const noexcept { return counters_; }
  bool tuning() const noexcept {
    return status_ == Status::waiting || status_ == Status::exciting ||
           status_ == Status::verifying || status_ == Status::paused;
  }
  //! The gains running now, the best of this session, the committed ones, the current candidate.
  const Gains<Scalar>& gains() const noexcept { return pid_.gains(); }
  const Gains<Scalar>& best_gains() const noexcept { return best_; }
  const Gains<Scalar>& committed_gains() const noexcept { return committed_; }
  const Gains<Scalar>& candidate_gains() const noexcept { return candidate_; }
  Scalar best_cost() const noexcept { return best_cost_; }
  Scalar last_cost() const noexcept { return last_cost_; }
  Scalar verification_cost() const noexcept { return verify_cost_; }
  //! The bounds of learning in force: as set, else the defaults once the first window has run.
  Scalar effort_bound() const noexcept { return max_abs_u_; }
  Scalar overshoot_bound() const noexcept { return max_overshoot_; }
  //! The indicators of the last analysed window.
  const WindowIndicators<Scalar>& last_indicators() const noexcept { return last_; }
  //! The setpoint offset applied now (the excitation).
  Scalar excitation() const noexcept { return offset_; }
  //! The low-pass filtered error r - y and rate dy/dt the calm test and the rate limit see.
  Scalar filtered_error() const noexcept { return ef_; }
  Scalar filtered_rate() const noexcept { return rate_; }
  const Settings<Scalar>& settings() const noexcept { return s_; }

  //! The end-of-window work the next waiting tick does (for cost measurements and tracing).
  enum class Stage : std::uint8_t { finalize, evaluate, policy, propose };
  //! True when a window's analysis or a policy query is under way; stage() says which part.
  bool analysing() const noexcept { return !ready_; }
  Stage stage() const noexcept { return stage_; }

 private:

  static SetupError validate(const Settings<Scalar>& s, const PolicyView<Scalar>& p,
                             const Workspace<Scalar>& w) noexcept {
    const auto fin = [](Scalar v) { return std::isfinite(v); };
    const auto pos = [&](Scalar v) { return fin(v) && v > 0; };
    if (!pos(s.sample_time)) return SetupError::sample_time;
    if (!fin(s.amplitude) || s.amplitude == 0) return SetupError::amplitude;
    if (!pos(s.window) || !fin(s.rest_time) || s.rest_time < 0) return SetupError::window;
    const PidConfig<Scalar>& c = s.pid;
    if (!c.gains.finite() || !(c.gains.n > 0) || std::isnan(c.u_min) || std::isnan(c.u_max) ||
        c.u_min > c.u_max || c.u_min == std::numeric_limits<Scalar>::infinity() ||
        c.u_max == -std::numeric_limits<Scalar>::infinity() || !fin(c.setpoint_weight_p) ||
        !fin(c.setpoint_weight_d) || !(c.tracking_gain >= 0) || !fin(c.tracking_gain))
      return SetupError::pid;
    const Learning<Scalar>& l = s.learning;
    const CostDefinition<Scalar>& k = l.cost;
    if (!fin(k.target_overshoot) || !fin(k.target_error) || !pos(k.target_rise) ||
        !pos(k.target_settle) || !(fin(k.a) && k.a >= 0) || !(fin(k.b) && k.b >= 0) ||
        !(fin(k.c) && k.c >= 0) || !(fin(k.d) && k.d >= 0))
      return SetupError::cost;
    if (l.max_cycles < 1 || !(fin(l.threshold) && l.threshold >= 0) ||
        !(fin(l.alpha) && l.alpha >= 0 && l.alpha <= 1) ||
        !(l.initial_step > 0 && l.initial_step <= 1) || !(fin(l.step_growth) && l.step_growth >= 1) ||
        !(l.step_shrink > 0 && l.step_shrink < 1) || !(l.min_step > 0 && l.min_step < l.initial_step) ||
        !(l.explore_below > 0 && l.explore_below <= l.initial_step) ||
        !(l.explore_scale > 0 && l.min_explore_scale > 0 && l.min_explore_scale < l.explore_scale) ||
        !fin(l.explore_scale) || l.refine_restarts < 0 ||
        !(l.refinement == Refinement::nelder_mead || l.refinement == Refinement::probes))
      return SetupError::learning;
    if (!l.bounds.valid()) return SetupError::bounds;
    const Safety<Scalar>& f = s.safety;
    if (!pos(f.calm_error) || !pos(f.calm_rate) || !pos(f.calm_time) || !pos(f.rate_filter_time) || !pos(f.noise_time) ||
        !pos(f.abort_error) || !(fin(f.abort_rate) && f.abort_rate >= 0) ||
        !(fin(f.calm_timeout) && f.calm_timeout >= 0) || !(f.tail_fraction > 0 && f.tail_fraction <= 1) ||
        !pos(f.tail_band) || !(f.tail_decay > 0 && f.tail_decay <= 1) ||
        !pos(f.saturation_time) || !pos(f.setpoint_tolerance) || !(fin(f.max_dt_factor) && f.max_dt_factor >= 1) ||
        f.max_aborts < 0 || !(fin(f.verify_tolerance) && f.verify_tolerance >= 0) ||
        !(fin(f.max_overshoot) && f.max_overshoot >= 0) || std::isnan(f.y_min) || std::isnan(f.y_max) ||
        !(f.y_min < f.y_max) || !(fin(f.max_abs_u) && f.max_abs_u >= 0) ||
        f.bound_persistence < 1 || f.bound_persistence > 1000)
      return SetupError::safety;
    if (s.analysis_samples_per_tick < 1) return SetupError::learning;
    if (!p.valid()) return SetupError::policy;
    const int need = required_capacity(s);
    if (!w.t || !w.y || !w.u || !w.policy || need == 0 || w.capacity < need ||
        w.policy_size < 2 * p.widest())
      return SetupError::workspace;
    return SetupError::ok;
  }

  //! Once per tick while a window or its candidate runs; in_window: the step is on (the
  //! overshoot bound applies).
  AbortReason excursion(Scalar e, Scalar y, Scalar u, bool in_window) noexcept {
    const Scalar amp = std::abs(s_.amplitude);
    const int n = s_.safety.bound_persistence;
    const bool y_out = !(y >= s_.safety.y_min && y <= s_.safety.y_max);  // NaN is out
    const bool u_out = !(std::abs(u) <= max_abs_u_);
    const bool over = in_window && (y - y_base_) / s_.amplitude - 1 > max_overshoot_;
    const bool y_crossed = y_crossing_.add(y_out, n), u_crossed = u_crossing_.add(u_out, n);
    const bool over_crossed = overshoot_crossing_.add(over, n);
    if (std::abs(e) > s_.safety.abort_error * amp) return AbortReason::error_limit;
    if (std::abs(rate_) > abort_rate_ * amp + 6 * noise_.rate_std) return AbortReason::rate_limit;
    if (sat_for_ > s_.safety.saturation_time) return AbortReason::saturation;
    if (y_crossed) return AbortReason::output_bound;
    if (u_crossed) return AbortReason::effort_bound;
    if (over_crossed) return AbortReason::overshoot_bound;
    return AbortReason::none;
  }

  static bool learning_bound(AbortReason why) noexcept {
    return why == AbortReason::output_bound || why == AbortReason::effort_bound ||
           why == AbortReason::overshoot_bound;
  }

  //! The bounds before the first window: as set, else the PID's limits (|u|) or none.
  void reset_bounds() noexcept {
    const Safety<Scalar>& f = s_.safety;
    const Scalar inf = std::numeric_limits<Scalar>::infinity();
    max_overshoot_ = f.max_overshoot > 0 ? f.max_overshoot : inf;
    max_abs_u_ = f.max_abs_u > 0 ? f.max_abs_u : default_max_abs_u(s_.pid.u_min, s_.pid.u_max, inf);
    bounds_resolved_ = false;
  }

  //! The defaults from the first window, as uslc::resolve_safety takes them from the initial
  //! experiment.
  void resolve_bounds() noexcept {
    const Safety<Scalar>& f = s_.safety;
    if (!(f.max_overshoot > 0)) max_overshoot_ = default_max_overshoot(last_.overshoot / 100);
    if (!(f.max_abs_u > 0)) max_abs_u_ = default_max_abs_u(s_.pid.u_min, s_.pid.u_max, peak_abs_u_);
    bounds_resolved_ = true;
  }

  bool calm(Scalar) const noexcept {
    const Scalar amp = std::abs(s_.amplitude);
    return std::abs(ef_) <= s_.safety.calm_error * amp + 4 * noise_.error_std &&
           std::abs(rate_) <= s_.safety.calm_rate * amp + 4 * noise_.rate_std;
  }

  void enter_waiting() noexcept {
    status_ = Status::waiting;
    offset_ = 0;
    rest_for_ = waited_ = rest_time_;  // the first window needs calm only
    calm_for_ = 0;
  }

  //! A tick without a usable measurement or time: an open window is aborted; a rest starts
  //! over, since the loop was not seen settling through it (a fault that recurs every few
  //! seconds then puts the next window just after one, not across the next). The calm
  //! timeout still counts from the start of the rest.
  void fault(bool window_open, AbortReason why) noexcept {
    calm_for_ = 0;
    if (window_open) abort_window(why);
    else if (status_ == Status::waiting) rest_for_ = 0;
  }

  void open_window(Scalar setpoint) noexcept {
    base_ = setpoint;
    // From the loop's filtered output: after a rest the slowest modes are still decaying (a
    // window starts from calm, not from rest) and their offset would bias every indicator.
    y_base_ = s_.measure_from_output ? setpoint - ef_ : setpoint;
    u_base_ = pid_.last_output();
    // Under noise (the running estimate), the window reads through it.
    analyzer_.begin(s_.amplitude, s_.levels,
                    noise_reading(noise_.sample_std, s_.amplitude, s_.window / s_.sample_time,
                                  s_.safety.tail_fraction));
    t_ = 0;
    peak_abs_u_ = 0;
    y_crossing_.reset(), u_crossing_.reset(), overshoot_crossing_.reset();
    offset_ = s_.amplitude;
    // The window's first sample is the next tick, whose setpoint carries the step.
    status_ = verifying_ ? Status::verifying : Status::exciting;
    if (!verifying_ && !pid_.set_gains(candidate_)) candidate_ = pid_.gains();
    ++counters_.windows_started;
    event_ = Event::window_started;
  }

  void close_window() noexcept {
    offset_ = 0;
    y_crossing_.reset(), u_crossing_.reset(), overshoot_crossing_.reset();
    ++counters_.windows_completed;
    event_ = Event::window_completed;
    status_ = Status::waiting;
    rest_for_ = waited_ = 0;
    calm_for_ = 0;
    ready_ = false;
    judging_ = true;
    stage_ = Stage::finalize;
    analyzer_.start_finalize(false, s_.safety.tail_fraction);
  }

  void abort_window(AbortReason why) noexcept {
    offset_ = 0;
    ++counters_.windows_aborted;
    ++counters_.aborts[static_cast<int>(why)];
    abort_ = why;
    event_ = Event::window_aborted;
    const bool unsafe = why == AbortReason::error_limit || why == AbortReason::rate_limit ||
                        why == AbortReason::saturation || learning_bound(why);
    status_ = Status::waiting;
    rest_for_ = waited_ = 0;
    calm_for_ = 0;
    if (unsafe) {
      candidate_unsafe(why);
      return;
    }
    revert_to_best();
    ready_ = true;  // the same candidate runs again after calm
    if (++session_aborts_ > s_.safety.max_aborts) fail(Failure::too_many_aborts);
  }

  //! In a transient (Pid::set_gains_in_transient): the integrator keeps its value.
  void revert_to_best() noexcept {
    if (!(pid_.gains().kp == best_.kp && pid_.gains().ki == best_.ki && pid_.gains().kd == best_.kd)) {
      if (!pid_.set_gains_in_transient(best_)) pid_.set_gains(best_);
      ++counters_.reverts;
    }
  }

  //! The running candidate hit a safety limit: back to the best gains at once, a failed cycle.
  void candidate_unsafe(AbortReason why) noexcept {
    judging_ = false;
    abort_ = why;
    event_ = Event::window_aborted;
    revert_to_best();
    status_ = Status::waiting;
    offset_ = 0;
    ready_ = true;
    if (verifying_) {
      fail(Failure::verification_failed);
      return;
    }
    if (!have_best_) {
      fail(Failure::initial_unsafe);
      return;
    }
    // A bound of learning (y, |u|, overshoot) rejects the candidate, as the tuner's constraints
    // do, and learning goes on (max_cycles bounds it); the emergency limits count to max_aborts.
    if (!learning_bound(why) && ++session_aborts_ > s_.safety.max_aborts) {
      fail(Failure::too_many_aborts);
      return;
    }
    ++counters_.cycles;
    ++episode_;
    last_cost_ = std::numeric_limits<Scalar>::infinity();
    judge(false, false, diverged_cost());
  }

  //! A pause during the analysis: the pending window counts as not run.
  void candidate_discarded() noexcept {
    judging_ = false;
    revert_to_best();
    ready_ = true;
  }

  void fail(Failure why) noexcept {
    failure_ = why;
    judging_ = false;
    verifying_ = false;
    pid_.set_gains(committed_);
    ++counters_.reverts;
    status_ = Status::failed;
    offset_ = 0;
    ready_ = true;
    event_ = why == Failure::verification_failed ? Event::verification_failed : event_;
  }

  //! Bounded work per tick: the standard-indicator pass, the evaluation, one network layer.
  void analyse() noexcept {
    switch (stage_) {
      case Stage::finalize:
        if (analyzer_.finalize_step(s_.analysis_samples_per_tick)) stage_ = Stage::evaluate;
        return;
      case Stage::evaluate:
        evaluate();
        return;
      case Stage::policy:
        if (eval_.step()) stage_ = Stage::propose;
        return;
      case Stage::propose:
        eval_.finish(prediction_);
        prediction_valid_ = true;
        propose();
        return;
    }
  }

  void evaluate() noexcept {
    judging_ = false;
    analyzer_.result(last_);
    const Learning<Scalar>& l = s_.learning;
    const CostIndicators<Scalar> ci = cost_indicators(last_, l.cost.indicators);
    last_cost_ = cost(ci, l.cost, s_.window, s_.amplitude);
    last_cost_std_ = cost_std(last_, l.cost.indicators, l.cost, s_.window, s_.amplitude);
    // Differences within the noise of the difference are none (uslc::Incumbent::beats).
    const Scalar noise = std::sqrt(last_cost_std_ * last_cost_std_ + best_cost_std_ * best_cost_std_);
    // Settled: the tail of the window within the band (NaN, diverged, is not), widened by what
    // the noise puts between a tail sample and the final one (the largest of a few hundred
    // differences of two noisy samples: about 4.4 sd; 6).
    const Scalar band = s_.safety.tail_band * std::abs(s_.amplitude) + 6 * noise_.sample_std;
    const Scalar decayed = s_.safety.tail_decay * last_.pre_tail_deviation;
    const bool tail_ok = last_.tail_deviation <= (decayed > band ? decayed : band);
    // Over the overshoot bound: unsafe, judged as an unsettled window (never accepted).
    const bool over = bounds_resolved_ && last_.overshoot / 100 > max_overshoot_;
    if (over) ++counters_.over_bound;
    const bool settled = tail_ok && !over;
    if (verifying_) {
      verify_cost_ = last_cost_;
      const Scalar limit = best_cost_ * (1 + s_.safety.verify_tolerance);
      const bool ok = settled && std::isfinite(last_cost_) &&
                      last_cost_ <= (limit > l.threshold ? limit : l.threshold) + 2 * noise;
      ready_ = true;
      if (!ok) {
        fail(Failure::verification_failed);
        return;
      }
      finish_verified();
      return;
    }
    ++counters_.cycles;
    ++episode_;
    const bool first = !have_best_;
    if (first && !settled) {  // the running gains do not settle: nothing to learn from safely
      ready_ = true;
      fail(Failure::initial_unsafe);
      return;
    }
    if (first) resolve_bounds();
    const bool accepted = first || (settled && last_cost_ < best_cost_ - noise);
    if (!tail_ok) ++counters_.unsettled;
    if (accepted) {
      best_ = candidate_;
      best_cost_ = last_cost_;
      best_cost_std_ = last_cost_std_;
      best_ind_ = last_;
      best_ci_ = ci;
      have_best_ = true;
      prediction_valid_ = false;
      features(last_, false, best_, l.cost, s_.window, s_.amplitude, best_features_);
    }
    // An unsettled window is a marginal loop: the optimiser sees it as diverged.
    judge(accepted, first, settled ? last_cost_ : diverged_cost());
  }

  //! J of a diverged experiment (every indicator missing), as uslc::tune scores one.
  Scalar diverged_cost() const noexcept {
    const Scalar nan = std::numeric_limits<Scalar>::quiet_NaN();
    return cost(CostIndicators<Scalar>{nan, nan, nan, nan}, s_.learning.cost, s_.window, s_.amplitude);
  }

  //! Algorithm 1's evaluator and step control after a cycle (uslc::tune's rules); told is the
  //! window's cost as the refinement sees it.
  void judge(bool accepted, bool first, Scalar told) noexcept {
    const Learning<Scalar>& l = s_.learning;
    if (refining_) refiner_.tell(told);
    if (accepted) {
      ++counters_.accepted;
      event_ = Event::candidate_accepted;
      if (refining_) {
        // uslc::tune: the refinement alone decides the next point.
      } else if (exploring_) {
        probes_.improved();  // back to the policy; the probes resume from this one
        exploring_ = false;
        step_ = l.initial_step;
      } else if (!first) {
        step_ = step_ * l.step_growth < 1 ? step_ * l.step_growth : Scalar(1);
      }
    } else {
      ++counters_.rejected;
      event_ = Event::candidate_rejected;
      revert_to_best();
      if (refining_) {
      } else if (exploring_) {
        probes_.failed();
      } else {
        step_ *= l.step_shrink;
        if (l.explore && step_ < l.explore_below) {
          if (l.refinement == Refinement::nelder_mead) {
            refining_ = true;
            restarts_ = 0;
            start_refinement(l.explore_scale);
          } else {
            exploring_ = true;
            probes_.resume();
          }
        }
      }
    }
    // Stop tests on the best so far; max_cycles bounds the session.
    StopReason why = StopReason::none;
    if (best_cost_ <= l.threshold) why = StopReason::threshold;
    else if (l.stop_when_target_met && target_met(best_ci_, l.cost, s_.amplitude)) why = StopReason::target;
    else if (!refining_ && (exploring_ ? probes_.scale() < l.min_explore_scale : step_ < l.min_step)) why = StopReason::stalled;
    else if (episode_ >= l.max_cycles) why = StopReason::cycles;
    else if (refining_) {
      // Converged: again from the best with a bolder step, refine_restarts times (bounded work:
      // a start is three logarithms and a few comparisons).
      while (!refiner_.ask(refine_point_)) {
        if (restarts_ >= l.refine_restarts) {
          why = StopReason::stalled;
          break;
        }
        ++restarts_;
        Scalar scale = l.explore_scale;
        for (int i = 0; i < restarts_; ++i) scale *= 2;
        start_refinement(scale);
      }
    }
    if (why != StopReason::none) {
      stop_ = why;
      event_ = Event::learning_stopped;
      refining_ = false;
      candidate_ = best_;
      pid_.set_gains(best_);
      ready_ = true;
      if (s_.safety.verify) verifying_ = true;
      else finish_verified();
      return;
    }
    if (exploring_ || refining_ || prediction_valid_) {
      propose();
      return;
    }
    ++counters_.policy_queries;
    eval_.begin(best_features_);
    stage_ = Stage::policy;
    ready_ = false;
  }

  //! uslc::tune's start_refinement: Nelder–Mead over ln K from the best gains, in a box of two
  //! decades around them inside the bounds (a gain that is not positive stays fixed). Its first
  //! point is the best itself, whose cost is known: told without an experiment.
  void start_refinement(Scalar step) noexcept {
    const GainBounds<Scalar>& g = s_.learning.bounds;
    const Scalar b[3] = {best_.kp, best_.ki, best_.kd};
    const Scalar lo_bound[3] = {g.min.kp, g.min.ki, g.min.kd};
    const Scalar hi_bound[3] = {g.max.kp, g.max.ki, g.max.kd};
    Scalar x0[3] = {}, lo[3] = {}, hi[3] = {};
    for (int i = 0; i < 3; ++i) {
      if (!(b[i] > 0)) continue;  // lo == hi == 0: not refined
      x0[i] = std::log(b[i]);
      const LogInterval<Scalar> box = log_box_holding(x0[i], lo_bound[i], hi_bound[i]);
      lo[i] = box.lo, hi[i] = box.hi;
    }
    ++counters_.refinements;
    refiner_.begin(x0, lo, hi, step, s_.learning.min_explore_scale);
    Scalar first[3];
    if (refiner_.ask(first) && first[0] == x0[0] && first[1] == x0[1] && first[2] == x0[2])
      refiner_.tell(best_cost_);
  }

  void propose() noexcept {
    const Learning<Scalar>& l = s_.learning;
    Gains<Scalar> proposal = best_;
    if (refining_) {
      Scalar* g[3] = {&proposal.kp, &proposal.ki, &proposal.kd};
      for (int i = 0; i < 3; ++i)
        if (*g[i] > 0) *g[i] = std::exp(refine_point_[i]);
      ++counters_.refine_windows;
    } else if (exploring_) {
      Scalar* g[3] = {&proposal.kp, &proposal.ki, &proposal.kd};
      *g[probes_.gain()] *= std::exp(probes_.log_factor());
      ++counters_.probe_windows;
    } else {
      proposal = move(best_, prediction_, step_, policy_.labels, l.alpha);
    }
    candidate_ = limit_gains(best_, proposal, l.bounds);
    ready_ = true;
  }

  void finish_verified() noexcept {
    verifying_ = false;
    status_ = Status::done;
    event_ = Event::verified;
    pid_.set_gains(best_);
    if (s_.safety.auto_commit) commit();
  }

  Settings<Scalar> s_{};
  PolicyView<Scalar> policy_{};
  StreamingStepAnalyzer<Scalar> analyzer_{};
  PolicyEvaluation<Scalar> eval_{};
  Pid<Scalar> pid_{};
  Status status_ = Status::idle;
  Event event_ = Event::none;
  AbortReason abort_ = AbortReason::none;
  Failure failure_ = Failure::none;
  StopReason stop_ = StopReason::none;
  Stage stage_ = Stage::finalize;
  Counters counters_{};
  // loop state
  Scalar offset_ = 0, base_ = 0, y_base_ = 0, u_base_ = 0, t_ = 0, rest_for_ = 0, calm_for_ = 0, sat_for_ = 0;
  Scalar y_prev_ = 0, rate_ = 0, ef_ = 0, abort_rate_ = 1, rest_time_ = 1, calm_timeout_ = 1;
  Scalar waited_ = 0;  //!< since the rest began; faults do not restart it (the calm timeout)
  bool y_prev_valid_ = false;
  //! The running noise estimate and the standard deviations it leaves in the filtered error
  //! and rate (first-order low-pass, coefficient a: white noise of variance v leaves
  //! v a / (2 - a) in the error, and its first difference over dt v (a / dt)^2 2 / (2 - a)).
  struct NoiseFloor {
    Scalar y[3] = {0, 0, 0};  //!< the last three measurements, newest first
    int seen = 0;
    Scalar variance = 0, sample_std = 0, error_std = 0, rate_std = 0;
    void add(Scalar m, Scalar weight, Scalar clip) noexcept {
      if (seen >= 3) {
        const Scalar d3 = std::min(std::abs(m - 3 * y[0] + 3 * y[1] - y[2]), clip);
        variance += weight * (d3 * d3 / 20 - variance);
      } else {
        ++seen;
      }
      y[2] = y[1], y[1] = y[0], y[0] = m;
    }
    //! Below the noise threshold (1e-4 of the step, metrics/noise.hpp) nothing widens: a
    //! noise-free loop's third differences are of order its third derivative times dt^3.
    void floors(Scalar a, Scalar dt, Scalar amplitude) noexcept {
      const bool noisy = variance > Scalar(1e-8) * amplitude * amplitude;
      sample_std = noisy ? std::sqrt(variance) : Scalar(0);
      error_std = noisy ? std::sqrt(variance * a / (2 - a)) : Scalar(0);
      rate_std = noisy ? std::sqrt(variance * 2 / (2 - a)) * a / dt : Scalar(0);
    }
  } noise_{};
  // the safety bounds in force (reset_bounds, resolve_bounds) and their persistence counters
  Scalar max_overshoot_ = 0, max_abs_u_ = 0, peak_abs_u_ = 0;
  bool bounds_resolved_ = false;
  PersistentCrossing y_crossing_{}, u_crossing_{}, overshoot_crossing_{};
  // learning state
  Gains<Scalar> committed_{}, best_{}, candidate_{};
  Scalar best_cost_ = 0, last_cost_ = 0, verify_cost_ = 0;
  Scalar best_cost_std_ = 0, last_cost_std_ = 0;  //!< J's standard errors (cost_std)
  WindowIndicators<Scalar> last_{}, best_ind_{};
  CostIndicators<Scalar> best_ci_{};
  Scalar best_features_[kFeatures] = {};
  Scalar prediction_[kOutputs] = {};
  bool have_best_ = false, prediction_valid_ = false, exploring_ = false, verifying_ = false;
  bool ready_ = true;   //!< no analysis or policy work pending
  bool judging_ = false;  //!< a closed window's candidate awaits its verdict
  Scalar step_ = 1;
  ProbeRule<Scalar> probes_{Scalar(0.5)};  //!< Refinement::probes
  int episode_ = 0, session_aborts_ = 0;
  NelderMead<Scalar, 3> refiner_{};  //!< the refinement over ln K (refining_)
  Scalar refine_point_[3] = {};      //!< its point under trial
  bool refining_ = false;
  int restarts_ = 0;
};

}  // namespace uslc::runtime
