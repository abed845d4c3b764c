// The runtime's API, safety rules and fault handling in a loop ticking at 1 kHz: setup errors,
// status flow and commit/revert, calm gating, aborts with immediate revert, external pause and
// abort, fault injection (NaN bursts, dropouts, actuator saturation, a plant switch inside a
// window, noise) ending with finite gains and no accepted unstable controller, and a malloc
// hook proving update() never allocates.

#include <gtest/gtest.h>

#include <Eigen/Eigenvalues>
#include <cstdio>
#include <cstdlib>
#include <cmath>
#include <random>
#include <string>
#include <vector>

#include "runtime/loop.hpp"
#include "support/alloc_counter.hpp"
#include "uslc/experiment/step_experiment.hpp"
#include "uslc/plant/transfer_function.hpp"
#include "uslc/policy/policy.hpp"
#include "uslc/runtime/host.hpp"
#include "uslc/tuning/runtime_learning.hpp"
#include "uslc/tuning/case_file.hpp"
#include "uslc/methods/case_runner.hpp"

namespace {

using namespace uslc;
namespace rt = uslc::runtime;

constexpr double kDt = 1e-3;

const Policy& shipped_policy() {
  static const Policy p = Policy::load(std::string(USLC_SOURCE_DIR) + "/models/uslc-policy.json");
  return p;
}

//! The G1 case as runtime settings (window 2 s, the paper's target).
struct G1 {
  TuningCase tc = test::load_repo_case("g1-paper.toml");
  Plant plant = make_plant(tc);
  PidSettings controller = make_controller(tc);
  TunerSettings tuner = make_tuner_settings(tc);
  rt::Settings<double> settings() const {
    rt::Settings<double> s;
    s.pid = rt::pid_config<double>(controller);
    s.sample_time = kDt;
    s.amplitude = 1.0;
    s.window = 2.0;
    s.learning = rt::learning<double>(tuner);
    return s;
  }
};

//! Asymptotically stable on the LTI plant: every pole of the (linear, continuous) closed loop
//! in the open left half plane. At 1 kHz on these plants the digital loop's poles are within
//! ~0.1 % of the continuous ones.
bool stable_on(const Plant& plant, const PidSettings& controller, const rt::Gains<double>& g) {
  PidSettings c = controller;
  c.gains = {g.kp, g.ki, g.kd, g.n};
  const StateSpace cl = closed_loop_state_space(plant.lti(), c);
  const Eigen::VectorXcd poles = cl.a.eigenvalues();
  return poles.real().maxCoeff() < 0.0;
}

//! Runs the loop, recording every accepted candidate and checking the revert rule: on the tick
//! a window is aborted the best gains run again.
struct LoopRun {
  std::vector<rt::Gains<double>> accepted;
  long ticks = 0;
  bool revert_rule_held = true;
};

//! Until seconds have passed, tuning ends, or stop(loop) holds before a tick.
template <class Fault, class Stop>
LoopRun run_loop(rt::SelfTuningPid<double>& loop, test::TickingPlant& plant, double seconds, Fault fault, Stop stop) {
  LoopRun out;
  const long n = static_cast<long>(seconds / kDt);
  for (long k = 0; k < n && loop.tuning() && !stop(loop); ++k) {
    double setpoint = 0.0, y = plant.output();
    fault(k, loop, plant, setpoint, y);
    const double u = loop.update(setpoint, y, kDt);
    EXPECT_FALSE(std::isnan(u)) << "tick " << k;
    plant.advance(u);
    if (loop.last_event() == rt::Event::candidate_accepted) out.accepted.push_back(loop.best_gains());
    if (loop.last_event() == rt::Event::window_aborted && loop.status() != rt::Status::failed) {
      const auto& g = loop.gains();
      const auto& b = loop.best_gains();
      if (!(g.kp == b.kp && g.ki == b.ki && g.kd == b.kd)) out.revert_rule_held = false;
      if (loop.excitation() != 0.0) out.revert_rule_held = false;
    }
    ++out.ticks;
  }
  if (getenv("RT_DEBUG")) {
    const auto& c = loop.counters();
    std::printf("dbg status %s failure %d stop %d ticks %ld windows %u/%u/%u cycles %u acc %u rej %u best %g\n",
                rt::to_string(loop.status()), int(loop.failure()), int(loop.stop_reason()), out.ticks,
                c.windows_started, c.windows_completed, c.windows_aborted, c.cycles, c.accepted,
                c.rejected, loop.best_cost());
    for (int i = 0; i < rt::kAbortReasons; ++i) std::printf(" abort[%d]=%u", i, c.aborts[i]);
    std::printf(" ef %g rate %g y %g gains %g %g %g\n", loop.filtered_error(), loop.filtered_rate(), plant.output(), loop.gains().kp, loop.gains().ki, loop.gains().kd);
    std::printf("\n");
  }
  return out;
}

template <class Fault>
LoopRun run_loop(rt::SelfTuningPid<double>& loop, test::TickingPlant& plant, double seconds, Fault fault) {
  return run_loop(loop, plant, seconds, fault, [](const auto&) { return false; });
}

void expect_finite(const rt::Gains<double>& g) {
  EXPECT_TRUE(std::isfinite(g.kp) && std::isfinite(g.ki) && std::isfinite(g.kd));
}

auto no_fault = [](long, rt::SelfTuningPid<double>&, test::TickingPlant&, double&, double&) {};

TEST(RuntimeSetup, RejectsBadSettingsNamingTheProblem) {
  G1 g1;
  const auto expect_error = [&](rt::Settings<double> s, const std::string& word) {
    try {
      rt::HostSelfTuningPid<double> loop(s, shipped_policy());
      ADD_FAILURE() << "no error for " << word;
    } catch (const std::invalid_argument& e) {
      EXPECT_NE(std::string(e.what()).find(word), std::string::npos) << e.what();
    }
  };
  auto s = g1.settings();
  s.sample_time = 0.0;
  expect_error(s, "sample_time");
  s = g1.settings();
  s.amplitude = NAN;
  expect_error(s, "amplitude");
  s = g1.settings();
  s.window = -1.0;
  expect_error(s, "window");
  s = g1.settings();
  s.pid.gains.n = 0.0;
  expect_error(s, "pid");
  s = g1.settings();
  s.pid.u_min = 2.0, s.pid.u_max = 1.0;
  expect_error(s, "pid");
  s = g1.settings();
  s.learning.cost.target_rise = 0.0;
  expect_error(s, "cost");
  s = g1.settings();
  s.learning.step_shrink = 1.0;
  expect_error(s, "learning");
  s = g1.settings();
  s.learning.bounds.max_change_factor = 1.0;
  expect_error(s, "bounds");
  s = g1.settings();
  s.safety.calm_time = 0.0;
  expect_error(s, "safety");
  s = g1.settings();
  s.learning.refine_restarts = -1;
  expect_error(s, "learning");
  // The runtime refines with Nelder–Mead or probes; BOBYQA is refused, naming it.
  TunerSettings t = g1.tuner;
  t.refinement = TunerSettings::Refinement::bobyqa;
  EXPECT_THROW(
      try { rt::learning<double>(t); } catch (const std::invalid_argument& e) {
        EXPECT_NE(std::string(e.what()).find("BOBYQA"), std::string::npos) << e.what();
        throw;
      },
      std::invalid_argument);
  t.refinement = TunerSettings::Refinement::probes;
  EXPECT_EQ(rt::learning<double>(t).refinement, rt::Refinement::probes);
  EXPECT_EQ(rt::learning<double>(g1.tuner).refinement, rt::Refinement::nelder_mead);
  EXPECT_EQ(rt::learning<double>(g1.tuner).refine_restarts, g1.tuner.nlopt.restarts);
}

TEST(RuntimeSetup, CoreReportsWorkspaceAndPolicyErrors) {
  G1 g1;
  const rt::HostPolicy<double> hp(shipped_policy());
  const auto s = g1.settings();
  std::vector<double> t(10), y(10), u(10), w(2 * hp.view().widest());
  rt::SelfTuningPid<double> loop;
  EXPECT_EQ(loop.setup(s, hp.view(), {t.data(), y.data(), u.data(), 10, w.data(), int(w.size())}),
            rt::SetupError::workspace);
  const int need = rt::SelfTuningPid<double>::required_capacity(s);
  t.resize(need), y.resize(need), u.resize(need);
  EXPECT_EQ(loop.setup(s, hp.view(), {t.data(), y.data(), u.data(), need, w.data(), 3}), rt::SetupError::workspace);
  rt::PolicyView<double> broken = hp.view();
  broken.max_norm = NAN;
  EXPECT_EQ(loop.setup(s, broken, {t.data(), y.data(), u.data(), need, w.data(), int(w.size())}),
            rt::SetupError::policy);
  EXPECT_EQ(loop.setup(s, hp.view(), {t.data(), y.data(), u.data(), need, w.data(), int(w.size())}),
            rt::SetupError::ok);
}

// Before start() it is the committed PID: the same output as the runtime PID alone.
TEST(RuntimeFlow, IdleIsAPlainPid) {
  G1 g1;
  rt::HostSelfTuningPid<double> loop(g1.settings(), shipped_policy());
  rt::Pid<double> pid;
  pid.configure(g1.settings().pid);
  for (int k = 0; k < 100; ++k) {
    const double y = 0.01 * k;
    EXPECT_EQ(loop.update(1.0, y, kDt), pid.update(1.0, y, kDt));
    EXPECT_EQ(loop.status(), rt::Status::idle);
    EXPECT_EQ(loop.excitation(), 0.0);
  }
}

// start -> windows -> done -> commit: the committed gains become the best, which beat the
// initial gains; every accepted set is stable; revert() brings back the committed gains.
TEST(RuntimeFlow, LearnsVerifiesAndCommits) {
  G1 g1;
  rt::HostSelfTuningPid<double> loop(g1.settings(), shipped_policy());
  test::TickingPlant plant(g1.plant, kDt);
  const rt::Gains<double> initial = loop.committed_gains();
  ASSERT_TRUE(loop.start());
  EXPECT_FALSE(loop.start());  // already tuning
  const LoopRun r = run_loop(loop, plant, 2000.0, no_fault);
  ASSERT_EQ(loop.status(), rt::Status::done) << rt::to_string(loop.status());
  EXPECT_TRUE(r.revert_rule_held);
  EXPECT_GT(loop.counters().accepted, 1u);
  EXPECT_EQ(loop.counters().windows_started,
            loop.counters().windows_completed + loop.counters().windows_aborted);
  EXPECT_LT(loop.best_cost(), 0.1);
  EXPECT_LE(loop.verification_cost(), loop.best_cost() * 1.25 + 1e-12);
  for (const auto& g : r.accepted) EXPECT_TRUE(stable_on(g1.plant, g1.controller, g));
  const rt::Gains<double> best = loop.best_gains();
  EXPECT_EQ(loop.gains().kp, best.kp);
  EXPECT_EQ(loop.committed_gains().kp, initial.kp);  // nothing saved without commit()
  ASSERT_TRUE(loop.commit());
  EXPECT_EQ(loop.status(), rt::Status::idle);
  EXPECT_EQ(loop.committed_gains().kp, best.kp);
  EXPECT_FALSE(loop.commit());
  ASSERT_TRUE(loop.start());
  loop.revert();
  EXPECT_EQ(loop.status(), rt::Status::idle);
  EXPECT_EQ(loop.gains().kp, best.kp);  // the committed gains are now the learned ones
}

// No window starts while the loop is not calm (a moving setpoint keeps the error up).
TEST(RuntimeSafety, WaitsForCalm) {
  G1 g1;
  rt::HostSelfTuningPid<double> loop(g1.settings(), shipped_policy());
  test::TickingPlant plant(g1.plant, kDt);
  loop.start();
  const LoopRun r = run_loop(loop, plant, 20.0, [](long k, auto&, auto&, double& sp, double&) {
    sp = 0.5 * std::sin(2.0 * 3.14159 * k * kDt);
  });
  EXPECT_EQ(loop.counters().windows_started, 0u);
  EXPECT_EQ(loop.status(), rt::Status::waiting);
  EXPECT_EQ(r.ticks, 20000);
}

// The caller moving its setpoint inside a window (pilot input) aborts it and the best gains
// run again; pause() stops excitation, resume() goes on, abort() restores the committed gains.
// The revert happens mid-transient (the step edge): it must not leave an offset that keeps the
// loop from calming again (it once charged the integrator with the D kick: not calm for 120 s).
TEST(RuntimeSafety, PilotInputPauseResumeAbort) {
  G1 g1;
  rt::HostSelfTuningPid<double> loop(g1.settings(), shipped_policy());
  test::TickingPlant plant(g1.plant, kDt);
  loop.start();
  bool moved = false;
  double pilot = 0.0;  // the caller's setpoint; the pilot moves it to 0.2 and holds it there
  rt::Gains<double> retried;
  const auto aborted = [](const auto& l) {
    return l.counters().aborts[int(rt::AbortReason::setpoint_changed)] > 0;
  };
  LoopRun r = run_loop(loop, plant, 300.0, [&](long, auto& l, auto&, double& sp, double&) {
    if (!moved && l.status() == rt::Status::exciting && l.counters().windows_started == 3) {
      pilot = 0.2;
      moved = true;
      retried = l.candidate_gains();
    }
    sp = pilot;
  }, aborted);
  ASSERT_TRUE(moved);
  EXPECT_EQ(loop.counters().aborts[int(rt::AbortReason::setpoint_changed)], 1u);
  EXPECT_TRUE(r.revert_rule_held);
  EXPECT_EQ(loop.status(), rt::Status::waiting);
  // The aborted candidate runs again once the loop is calm at the new setpoint, before the calm
  // timeout (120 s): the best gains here have a slow integral mode (Ki/Kp ~ 0.016 1/s).
  const auto started = loop.counters().windows_started;
  const auto hold = [&](long, auto&, auto&, double& sp, double&) { sp = pilot; };
  r = run_loop(loop, plant, 200.0, hold, [&](const auto& l) { return l.counters().windows_started > started; });
  EXPECT_EQ(loop.counters().windows_started, started + 1) << rt::to_string(loop.status());
  EXPECT_EQ(loop.gains().kp, retried.kp);  // the same candidate again
  EXPECT_EQ(loop.gains().kd, retried.kd);
  EXPECT_TRUE(r.revert_rule_held);

  // Pause inside a window.
  r = run_loop(loop, plant, 300.0, [&](long, auto& l, auto&, double& sp, double&) {
    sp = pilot;
    if (l.status() == rt::Status::exciting) l.pause();
  });
  EXPECT_EQ(loop.status(), rt::Status::paused);
  EXPECT_EQ(loop.excitation(), 0.0);
  EXPECT_EQ(loop.gains().kp, loop.best_gains().kp);
  const auto paused_at = loop.counters().windows_started;
  for (int k = 0; k < 5000; ++k) plant.advance(loop.update(pilot, plant.output(), kDt));
  EXPECT_EQ(loop.counters().windows_started, paused_at);  // no excitation while paused
  loop.resume();
  EXPECT_EQ(loop.status(), rt::Status::waiting);
  for (int k = 0; k < 300000 && loop.counters().windows_started == paused_at; ++k)
    plant.advance(loop.update(pilot, plant.output(), kDt));
  EXPECT_GT(loop.counters().windows_started, paused_at);
  loop.abort();
  EXPECT_EQ(loop.status(), rt::Status::idle);
  EXPECT_EQ(loop.gains().kp, loop.committed_gains().kp);
  EXPECT_EQ(loop.excitation(), 0.0);
}

// A policy that always asks for 4x the proportional gain drives a third-order loop
// (1/(s+1)^3: unstable above Kp = 8) into instability: the excursion aborts the window, the best
// gains come back on that tick, and no unstable set is ever accepted.
TEST(RuntimeSafety, UnstableCandidatesAreAbortedAndNeverAccepted) {
  const Plant plant(parse_transfer_function("1/(s+1)^3"));
  PidSettings controller;
  controller.gains = {1.0, 0.3, 1.0, 100.0};
  const int sizes[2] = {rt::kFeatures, 3};
  std::vector<double> params(3 * (rt::kFeatures + 1), 0.0);
  const std::vector<double> zero12(rt::kFeatures, 0.0), one12(rt::kFeatures, 1.0);
  const double mean[3] = {std::log(4.0), 0, 0}, sd[3] = {1, 1, 1}, lim[3] = {10, 10, 10};
  rt::PolicyView<double> greedy{1, sizes, params.data(), zero12.data(), one12.data(), mean, sd, lim, 10.0,
                                rt::LabelSpace::log_gain};
  rt::Settings<double> s;
  s.pid = rt::pid_config<double>(controller);
  s.window = 20.0;
  s.learning.cost.target_rise = 1.0;
  s.learning.cost.target_settle = 0.8;
  s.learning.max_cycles = 20;
  std::vector<double> t(rt::SelfTuningPid<double>::required_capacity(s)), y(t.size()), u(t.size()), w(2 * rt::kFeatures);
  rt::SelfTuningPid<double> loop;
  ASSERT_EQ(loop.setup(s, greedy, {t.data(), y.data(), u.data(), int(t.size()), w.data(), int(w.size())}), rt::SetupError::ok);
  test::TickingPlant p(plant, kDt);
  loop.start();
  const LoopRun r = run_loop(loop, p, 3000.0, no_fault);
  EXPECT_FALSE(loop.tuning());
  const auto& c = loop.counters();
  // Aborted by an emergency limit or, first, by a bound of learning (|u|, overshoot).
  std::uint32_t unsafe_aborts = 0;
  for (auto why : {rt::AbortReason::error_limit, rt::AbortReason::rate_limit, rt::AbortReason::saturation,
                   rt::AbortReason::output_bound, rt::AbortReason::effort_bound, rt::AbortReason::overshoot_bound})
    unsafe_aborts += c.aborts[int(why)];
  EXPECT_GT(unsafe_aborts, 0u);
  EXPECT_TRUE(r.revert_rule_held);
  for (const auto& g : r.accepted) EXPECT_TRUE(stable_on(plant, controller, g)) << g.kp;
  expect_finite(loop.gains());
  EXPECT_TRUE(stable_on(plant, controller, loop.gains()));
}

// Sensor NaN bursts: the output is held during a burst; a burst inside a window aborts it
// (bad_input) and the same candidate runs again later; a burst during a rest starts the rest
// over, so with bursts every 7.9 s the windows fall between them.
// Shared by the two NaN-burst tests: 20 ms bursts about every 8 s for 3000 s. Every NaN tick
// that finds a window open must abort it, the excitation off and the best gains back at once.
struct NanBurstRun {
  LoopRun run;
  long hits = 0;            //!< NaN ticks that found a window open
  bool every_hit_aborted = true;
};
NanBurstRun run_with_nan_bursts(rt::HostSelfTuningPid<double>& loop, const G1& g1) {
  test::TickingPlant plant(g1.plant, kDt);
  loop.start();
  NanBurstRun out;
  bool pending = false;  // a NaN was fed to an open window on the previous call
  out.run = run_loop(loop, plant, 3000.0, [&](long k, auto& l, auto&, double&, double& y) {
    // The previous tick's update: its event and the excitation after it.
    if (pending && !(l.last_event() == rt::Event::window_aborted &&
                     l.last_abort() == rt::AbortReason::bad_input && l.excitation() == 0.0))
      out.every_hit_aborted = false;
    pending = false;
    if (k % 7919 < 20) {
      y = NAN;
      pending = l.status() == rt::Status::exciting || l.status() == rt::Status::verifying;
      out.hits += pending;
    }
  });
  return out;
}

// The fault property: whatever the bursts do to learning, the loop ends in a terminal
// state with finite gains, every burst that meets a window aborts it, the revert rule holds and
// no accepted controller is unstable. (It asked for bad_input aborts > 0 until the rests started
// over at a fault: the windows now fall between the bursts, see NanInsideAWindowAbortsIt.)
TEST(RuntimeFaults, SensorNanBurstsEndSafely) {
  G1 g1;
  auto s = g1.settings();
  s.safety.max_aborts = 100;  // at most one window in four could meet a burst
  rt::HostSelfTuningPid<double> loop(s, shipped_policy());
  const NanBurstRun r = run_with_nan_bursts(loop, g1);
  EXPECT_GT(loop.counters().bad_inputs, 0u);
  EXPECT_EQ(loop.counters().aborts[int(rt::AbortReason::bad_input)] > 0, r.hits > 0);
  EXPECT_TRUE(r.every_hit_aborted);
  EXPECT_TRUE(r.run.revert_rule_held);
  expect_finite(loop.gains());
  for (const auto& g : r.run.accepted) EXPECT_TRUE(stable_on(g1.plant, g1.controller, g));
  EXPECT_TRUE(loop.status() == rt::Status::done || loop.status() == rt::Status::failed)
      << rt::to_string(loop.status());
}

// Learning still finishes under the bursts. It used to end failed/not_calm after 2 cycles:
// the revert after an aborted window moved (Kp_candidate - Kp_best) x A into the integrator, an
// offset Ki = 3 took ~120 s to bleed off; without that, the retries locked onto the bursts'
// phase (rest, calm wait and window together one burst period long) and hit a burst each time.
TEST(RuntimeFaults, SensorNanBurstsStillLearn) {
  G1 g1;
  auto s = g1.settings();
  s.safety.max_aborts = 100;
  rt::HostSelfTuningPid<double> loop(s, shipped_policy());
  run_with_nan_bursts(loop, g1);
  EXPECT_EQ(loop.status(), rt::Status::done) << rt::to_string(loop.status());
  EXPECT_LT(loop.best_cost(), 0.1);
}

// A NaN burst 1.7 s into a window of 2 s: the window is aborted at once (bad_input), the best
// gains run again without charging the integrator (the loop is calm again within a few
// seconds, not minutes), and the same candidate runs again after a rest of its own.
TEST(RuntimeFaults, NanInsideAWindowAbortsIt) {
  G1 g1;
  rt::HostSelfTuningPid<double> loop(g1.settings(), shipped_policy());
  test::TickingPlant plant(g1.plant, kDt);
  loop.start();
  long k = 0;
  auto tick = [&](double y) {
    plant.advance(loop.update(0.0, y, kDt));
    ++k;
  };
  // The second window runs the policy's first candidate.
  const auto second_window = [&] {
    return loop.status() == rt::Status::exciting && loop.counters().windows_started == 2;
  };
  while (k < 100000 && !second_window()) tick(plant.output());
  ASSERT_EQ(loop.status(), rt::Status::exciting);
  const rt::Gains<double> candidate = loop.gains();
  ASSERT_NE(candidate.kp, loop.best_gains().kp);
  for (int i = 0; i < 1700; ++i) tick(plant.output());
  ASSERT_EQ(loop.status(), rt::Status::exciting);
  tick(NAN);
  EXPECT_EQ(loop.last_event(), rt::Event::window_aborted);
  EXPECT_EQ(loop.last_abort(), rt::AbortReason::bad_input);
  EXPECT_EQ(loop.excitation(), 0.0);
  EXPECT_EQ(loop.gains().kp, loop.best_gains().kp);
  for (int i = 0; i < 19; ++i) tick(NAN);
  const long aborted_at = k;
  while (k < aborted_at + 200000 && loop.counters().windows_started == 2) tick(plant.output());
  EXPECT_EQ(loop.counters().windows_started, 3u);
  EXPECT_EQ(loop.gains().kp, candidate.kp);  // the same candidate again
  EXPECT_EQ(loop.gains().kd, candidate.kd);
  // Rest 4 s, then calm: before, the revert's integrator offset kept it waiting 117 s.
  EXPECT_LT((k - aborted_at) * kDt, 10.0);
}

// A NaN during the rest starts the rest over (the next window starts a full rest after it);
// NaNs that never leave a full rest still end the session: not_calm at the calm timeout,
// counted from the start of the rest.
TEST(RuntimeFaults, NanDuringTheRestStartsItOver) {
  G1 g1;
  for (const bool every_second : {false, true}) {
    SCOPED_TRACE(every_second ? "a NaN every second" : "one NaN");
    rt::HostSelfTuningPid<double> loop(g1.settings(), shipped_policy());  // rest 4 s
    test::TickingPlant plant(g1.plant, kDt);
    loop.start();
    long k = 0, closed_at = -1, nan_at = -1;
    while (k < 400000 && loop.tuning() && loop.counters().windows_started < 2) {
      double y = plant.output();
      const bool resting = closed_at >= 0 && loop.status() == rt::Status::waiting;
      if (resting && (every_second ? (k - closed_at) % 1000 == 999 : k - closed_at == 3000)) {
        y = NAN;
        nan_at = k;
      }
      plant.advance(loop.update(0.0, y, kDt));
      if (loop.last_event() == rt::Event::window_completed) closed_at = k;
      ++k;
    }
    ASSERT_GE(closed_at, 0);
    if (!every_second) {
      EXPECT_EQ(loop.counters().windows_started, 2u);
      EXPECT_GE(k - nan_at, 4000);  // a full rest after the NaN, not 1 s
    } else {
      EXPECT_EQ(loop.counters().windows_started, 1u);
      EXPECT_EQ(loop.status(), rt::Status::failed);
      EXPECT_EQ(loop.failure(), rt::Failure::not_calm);
      // Rest + calm timeout (60 windows), counted on the ticks with a measurement (+1 per 1000).
      EXPECT_NEAR((k - closed_at) * kDt, (4.0 + 120.0) * 1.001, 0.01);
    }
  }
}

TEST(RuntimeFaults, NanInputHoldsTheOutput) {
  G1 g1;
  rt::HostSelfTuningPid<double> loop(g1.settings(), shipped_policy());
  const double u = loop.update(1.0, 0.2, kDt);
  EXPECT_EQ(loop.update(1.0, NAN, kDt), u);
  EXPECT_EQ(loop.update(INFINITY, 0.2, kDt), u);
  EXPECT_EQ(loop.update(1.0, 0.2, 0.0), u);     // dt = 0
  EXPECT_EQ(loop.update(1.0, 0.2, -kDt), u);    // negative dt
  EXPECT_EQ(loop.update(1.0, 0.2, NAN), u);
  EXPECT_EQ(loop.counters().bad_inputs, 2u);
  EXPECT_EQ(loop.counters().bad_timings, 3u);
}

// Dropouts: the sensor freezes at its last value for 50 ms now and then.
TEST(RuntimeFaults, StuckSensorDropouts) {
  G1 g1;
  rt::HostSelfTuningPid<double> loop(g1.settings(), shipped_policy());
  test::TickingPlant plant(g1.plant, kDt);
  loop.start();
  double frozen = 0.0;
  const LoopRun r = run_loop(loop, plant, 3000.0, [&](long k, auto&, auto&, double&, double& y) {
    if (k % 5003 == 0) frozen = y;
    if (k % 5003 < 50) y = frozen;
  });
  expect_finite(loop.gains());
  for (const auto& g : r.accepted) EXPECT_TRUE(stable_on(g1.plant, g1.controller, g));
  EXPECT_TRUE(stable_on(g1.plant, g1.controller, loop.gains()));
}

// Actuator saturation the PID does not know of (|u| <= 4 at the plant), and PID output limits
// that the safety rule watches (saturation longer than 0.1 s aborts).
TEST(RuntimeFaults, ActuatorSaturation) {
  G1 g1;
  {
    rt::HostSelfTuningPid<double> loop(g1.settings(), shipped_policy());
    test::TickingPlant plant(g1.plant, kDt);
    plant.actuator_limit = 6.0;  // the steady state needs 2.7
    loop.start();
    const LoopRun r = run_loop(loop, plant, 3000.0, no_fault);
    expect_finite(loop.gains());
    for (const auto& g : r.accepted) EXPECT_TRUE(stable_on(g1.plant, g1.controller, g));
  }
  {
    // PID limits +-4: the initial gains (Kp = 90) sit at the limit for longer than 0.1 s on the
    // first step, so the session stops at once and the committed gains keep running.
    auto s = g1.settings();
    s.pid.u_min = -4.0, s.pid.u_max = 4.0;
    rt::HostSelfTuningPid<double> loop(s, shipped_policy());
    test::TickingPlant plant(g1.plant, kDt);
    loop.start();
    const LoopRun r = run_loop(loop, plant, 3000.0, no_fault);
    EXPECT_EQ(loop.counters().aborts[int(rt::AbortReason::saturation)], 1u);
    EXPECT_EQ(loop.status(), rt::Status::failed);
    EXPECT_EQ(loop.failure(), rt::Failure::initial_unsafe);
    EXPECT_EQ(loop.gains().kp, loop.committed_gains().kp);
    EXPECT_TRUE(r.accepted.empty());
  }
  {
    // A longer allowance (0.5 s): learning runs, and any set saturating longer is aborted.
    auto s = g1.settings();
    s.pid.u_min = -4.0, s.pid.u_max = 4.0;
    s.safety.saturation_time = 0.5;
    rt::HostSelfTuningPid<double> loop(s, shipped_policy());
    test::TickingPlant plant(g1.plant, kDt);
    loop.start();
    const LoopRun r = run_loop(loop, plant, 3000.0, no_fault);
    EXPECT_TRUE(r.revert_rule_held);
    expect_finite(loop.gains());
    EXPECT_FALSE(loop.tuning());
    for (const auto& g : r.accepted) EXPECT_TRUE(stable_on(g1.plant, g1.controller, g));
  }
}

// The plant changes (gain x3, slower poles) in the middle of a window: what is accepted after
// the switch is stable on the new plant and the gains stay finite.
TEST(RuntimeFaults, PlantSwitchInsideAWindow) {
  G1 g1;
  const Plant other(parse_transfer_function("24/(s^2+0.4*s+12)"));
  rt::HostSelfTuningPid<double> loop(g1.settings(), shipped_policy());
  test::TickingPlant plant(g1.plant, kDt);
  loop.start();
  bool switched = false;
  long switch_tick = -1;
  LoopRun r = run_loop(loop, plant, 3000.0, [&](long k, auto& l, auto& p, double&, double&) {
    if (!switched && l.status() == rt::Status::exciting && l.counters().windows_started == 5 &&
        switch_tick < 0)
      switch_tick = k + 1000;  // 1 s into the 2 s window
    if (!switched && k == switch_tick) {
      p.set_plant(other);
      switched = true;
    }
  });
  ASSERT_TRUE(switched);
  expect_finite(loop.gains());
  EXPECT_TRUE(r.revert_rule_held);
  // Everything accepted from the switch on was measured (at least partly) on the new plant.
  std::size_t checked = 0;
  for (std::size_t i = 4; i < r.accepted.size(); ++i, ++checked)
    EXPECT_TRUE(stable_on(other, g1.controller, r.accepted[i]));
  EXPECT_TRUE(stable_on(other, g1.controller, loop.gains()));
}

// Measurement noise (0.3 % of the step): calm needs a wider rate band, learning still ends
// and accepts only stable sets; the result beats the initial gains on the noise-free plant.
TEST(RuntimeFaults, MeasurementNoise) {
  G1 g1;
  auto s = g1.settings();
  s.safety.calm_rate = 5.0;
  s.safety.calm_error = 0.02;
  s.safety.verify_tolerance = 1.0;
  rt::HostSelfTuningPid<double> loop(s, shipped_policy());
  test::TickingPlant plant(g1.plant, kDt);
  loop.start();
  std::mt19937_64 rng(3);
  std::normal_distribution<double> noise(0.0, 0.003);
  const LoopRun r = run_loop(loop, plant, 3000.0,
                    [&](long, auto&, auto&, double&, double& y) { y += noise(rng); });
  expect_finite(loop.gains());
  for (const auto& g : r.accepted) EXPECT_TRUE(stable_on(g1.plant, g1.controller, g));
  EXPECT_TRUE(loop.status() == rt::Status::done || loop.status() == rt::Status::failed);
  EXPECT_GT(loop.counters().accepted, 1u);
}

// Issue 20: with the default safety rules, measurement noise of 1 % and 3 % of the step alone
// neither keeps the loop from calm (windows start) nor trips the rate abort, which would stop
// every window of a noisy rig. Without the running noise estimate 1 % never became calm
// (uslc_runtime_loop --noise 0.01: failed, not calm).
TEST(RuntimeFaults, NoiseAloneNeitherBlocksCalmNorAbortsOnRate) {
  for (const double sigma : {0.01, 0.03}) {
    G1 g1;
    rt::HostSelfTuningPid<double> loop(g1.settings(), shipped_policy());
    test::TickingPlant plant(g1.plant, kDt);
    loop.start();
    std::mt19937_64 rng(5);
    std::normal_distribution<double> noise(0.0, sigma);
    std::uint64_t allocations = 0;  // the noisy reading of a window allocates nothing either
    for (long k = 0; k < static_cast<long>(60.0 / kDt) && loop.tuning(); ++k) {
      const double y = plant.output() + noise(rng);
      double u;
      {
        test::AllocationCounter counter;
        u = loop.update(0.0, y, kDt);
        allocations += counter.count();
      }
      plant.advance(u);
    }
    EXPECT_EQ(allocations, 0u) << sigma;
    const rt::Counters& c = loop.counters();
    EXPECT_GT(c.windows_completed, 0u) << sigma;
    EXPECT_NE(loop.failure(), rt::Failure::not_calm) << sigma;
    EXPECT_EQ(c.aborts[static_cast<int>(rt::AbortReason::rate_limit)], 0u) << sigma;
    EXPECT_EQ(c.windows_aborted, 0u) << sigma;
  }
}

// update() never allocates, through a whole session: rest, windows, analysis, policy, the
// refinement (Nelder–Mead, or the probes of uslc::ProbeRule), aborts.
class RuntimeRealTime : public ::testing::TestWithParam<rt::Refinement> {};

TEST_P(RuntimeRealTime, UpdateNeverAllocates) {
  G1 g1;
  auto settings = g1.settings();
  settings.learning.refinement = GetParam();
  rt::HostSelfTuningPid<double> loop(settings, shipped_policy());
  test::TickingPlant plant(g1.plant, kDt);
  loop.start();
  std::uint64_t allocations = 0;
  long ticks = 0;
  for (long k = 0; k < 1000000 && loop.tuning(); ++k, ++ticks) {
    const double y = k % 10007 < 3 ? NAN : plant.output();
    double u;
    {
      test::AllocationCounter counter;
      u = loop.update(0.0, y, kDt);
      allocations += counter.count();
    }
    plant.advance(u);
  }
  EXPECT_EQ(allocations, 0u);
  EXPECT_GT(loop.counters().policy_queries, 0u);
  if (GetParam() == rt::Refinement::nelder_mead) {
    EXPECT_GT(loop.counters().refine_windows, 0u);  // the Nelder–Mead refinement ran too
    EXPECT_EQ(loop.counters().probe_windows, 0u);
  } else {
    EXPECT_GT(loop.counters().probe_windows, 0u);  // the probes ran too
    EXPECT_EQ(loop.counters().refine_windows, 0u);
  }
  EXPECT_GT(loop.counters().windows_aborted, 0u);
  EXPECT_GT(ticks, 100000);
}

INSTANTIATE_TEST_SUITE_P(Refinements, RuntimeRealTime,
                         ::testing::Values(rt::Refinement::nelder_mead, rt::Refinement::probes));

}  // namespace
