// The safety frame of the tuner (docs/TUNING.md, "Safety constraints", "Stop when done",
// "Verification"): constraints apart from the cost, the settled stop, the final experiment.

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>

#include "uslc/analysis/loop_margins.hpp"
#include "uslc/methods/case_runner.hpp"
#include "uslc/tuning/case_file.hpp"
#include "uslc/tuning/evaluator.hpp"
#include "uslc/tuning/safety.hpp"
#include "uslc/tuning/tuner.hpp"

namespace uslc {
namespace {

const TransferFunction kG1 = parse_transfer_function("8/(s^2+0.878*s+21.5)");

SimulatedEnvironment g1_environment(double duration = 2.0) {
  PidSettings pid;
  pid.gains.n = 100;
  ExperimentSettings s;
  s.sample_time = 1e-3;
  s.duration = duration;
  return SimulatedEnvironment(Plant(kG1), pid, s);
}

TunerSettings settings(int cycles) {
  TunerSettings t;
  t.max_cycles = cycles;
  t.threshold = 0.0;
  t.stop_when_target_met = false;
  t.max_sensitivity = 0.0;
  t.model.proposals = 0;
  t.settle.experiments = 0;
  t.filter.enabled = false;  // the frame beneath the safety filter (tests/test_safety_filter.cpp)
  return t;
}

Predictor constant(double dkp, double dki, double dkd) {
  return [=](std::span<const double, kFeatureCount>, std::span<double, 3> out) {
    out[0] = dkp, out[1] = dki, out[2] = dkd;
  };
}

StepResponse response(std::vector<double> y, std::vector<double> u) {
  StepResponse r;
  for (std::size_t k = 0; k < y.size(); ++k) r.t.push_back(0.1 * static_cast<double>(k));
  r.y = std::move(y);
  r.u = std::move(u);
  r.duration = r.t.back();
  return r;
}

TEST(Safety, DefaultsFollowTheInitialLoop) {
  const StepResponse initial = response({0, 0.5, 1.2, 1.0}, {5, 2, -1, 1});
  StepEvaluation e;
  e.standard.overshoot = 20.0;  // below 30 %: the default bound is 30 %
  PidSettings pid;
  ExperimentSettings x;
  SafetyLimits l = resolve_safety({}, initial, e, pid, x);
  EXPECT_DOUBLE_EQ(l.max_overshoot, 0.3);
  EXPECT_DOUBLE_EQ(l.max_abs_u, 50.0);  // 10 x the initial peak |u| without finite limits
  e.standard.overshoot = 45.0;          // an initial loop above 30 % sets the bound itself
  pid.u_min = -4, pid.u_max = 7;        // finite limits are the effort bound
  l = resolve_safety({}, initial, e, pid, x);
  EXPECT_DOUBLE_EQ(l.max_overshoot, 0.45);
  EXPECT_DOUBLE_EQ(l.max_abs_u, 7.0);
  SafetyConstraints set;
  set.max_overshoot = 0.05, set.max_abs_u = 3, set.y_max = 1.1;
  l = resolve_safety(set, initial, e, pid, x);
  EXPECT_DOUBLE_EQ(l.max_overshoot, 0.05);
  EXPECT_DOUBLE_EQ(l.max_abs_u, 3.0);
  EXPECT_DOUBLE_EQ(l.y_max, 1.1);
}

TEST(Safety, ABoundIsCrossedOnlyPersistently) {
  SafetyLimits l;
  l.y_max = 1.1;
  l.persistence = 3;
  StepEvaluation e;
  e.standard.overshoot = 0.0;
  // Two samples above (noise) are not a crossing; three are, from the first of them.
  const StepResponse spike = response({0, 1.2, 1.2, 1.0, 1.0, 1.0}, {0, 0, 0, 0, 0, 0});
  EXPECT_EQ(first_crossing(spike, l), spike.y.size());
  EXPECT_EQ(safety_violation(spike, e, l), "");
  const StepResponse over = response({0, 1.0, 1.2, 1.3, 1.2, 1.0}, {0, 0, 0, 0, 0, 0});
  EXPECT_EQ(first_crossing(over, l), 2u);
  EXPECT_NE(safety_violation(over, e, l).find("outside"), std::string::npos);
  l.max_abs_u = 4.0;
  const StepResponse effort = response({0, 0, 0, 0}, {5, 5, 5, 5});
  EXPECT_NE(safety_violation(effort, e, l).find("|u| 5 > 4"), std::string::npos);
  e.standard.overshoot = 40.0;
  EXPECT_NE(safety_violation(spike, e, l).find("overshoot 40% > 30%"), std::string::npos);
}

TEST(Safety, AnUnsafeExperimentIsRecordedAndNeverTheBest) {
  // Less damping: G1's overshoot grows, past a bound of 5 % set on purpose, while J may fall.
  auto env = g1_environment();
  TunerSettings t = settings(12);
  t.safety.max_overshoot = 0.05;
  t.verification.enabled = false;
  const TuningResult r =
      tune(env, constant(0.5, 0.5, -1.0), LabelSpace::log_gain, {90, 3, 1, 100}, t);
  int unsafe = 0;
  for (const CycleRecord& c : r.history) {
    const bool over = c.evaluation.standard.overshoot > 5.0;
    EXPECT_EQ(c.unsafe, over || c.diverged) << "cycle " << c.cycle;
    if (c.unsafe) {
      ++unsafe;
      EXPECT_FALSE(c.unsafe_reason.empty());
      if (c.cycle > 0) {
        EXPECT_FALSE(c.accepted) << "cycle " << c.cycle;
      }
    }
  }
  EXPECT_GT(unsafe, 0);  // the test can fail: some experiment did break the bound
  EXPECT_EQ(r.unsafe_experiments, unsafe);
  EXPECT_LE(r.best.standard.overshoot, std::max(5.0, r.initial.standard.overshoot));
}

TEST(Settle, StopsWhenTheLastExperimentsStopPaying) {
  auto env = g1_environment();
  TunerSettings t = settings(100);
  t.settle.experiments = 6;
  t.verification.enabled = false;
  const TuningResult r = tune(env, constant(0, 0, 0), LabelSpace::log_gain, {90, 3, 1, 100}, t);
  // A policy that proposes no move: nothing can improve by 2 %, so the run settles early.
  EXPECT_EQ(r.stop_reason, StopReason::settled);
  EXPECT_FALSE(r.converged);
  EXPECT_LT(r.cycles, 100);
  const double then = r.history[r.history.size() - 1 - 6].best_cost;
  EXPECT_LE(then - r.best_cost, 0.02 * then);
  // Off: the budget.
  t.settle.experiments = 0;
  const TuningResult all = tune(env, constant(0, 0, 0), LabelSpace::log_gain, {90, 3, 1, 100}, t);
  EXPECT_NE(all.stop_reason, StopReason::settled);
}

TEST(Verification, GrowsTheWindowUntilTheLoopSettles) {
  // A sluggish loop (small gains) on a 2 s window: its 2 % band is reached later, so the
  // verification window grows past 2 s.
  auto env = g1_environment(2.0);
  TunerSettings t = settings(1);
  const TuningResult r = tune(env, constant(0, 0, 0), LabelSpace::log_gain, {1, 3, 0.05, 100}, t);
  const Verification& v = r.verification;
  ASSERT_TRUE(v.ran);
  EXPECT_TRUE(v.verified) << v.reason;
  EXPECT_GT(v.window, 2.0);
  EXPECT_GE(v.experiments, 2);
  EXPECT_LE(v.evaluation.standard.settling_time, v.window * 2.0 / 3.0);
  EXPECT_EQ(r.experiments, 1 + v.experiments);
  EXPECT_GT(v.peak_abs_u, 0.0);
}

TEST(Verification, ReportsMsFromTheResponseAndTheMarginsOnAnIdentifiedModel) {
  // Loops whose margins loop_margins computes on the true model: the verification's Ms,
  // estimated from its response without a model, within 2 % (the estimator's accuracy is about
  // 1 %, docs/SENSITIVITY.md), and the margins on the model it identified from that response
  // within 3 % (Ms, gain margin) and 2 degrees (phase margin). max_sensitivity is 0 here (no
  // check while learning): the verification estimates Ms all the same.
  struct Loop {
    const char* plant;
    PidGains gains;
    double duration, sample_time;
  };
  for (const Loop& loop : {Loop{"1/(s+1)^3", {1.0, 0.5, 0.0, 100}, 30.0, 0.01},
                           Loop{"8/(s^2+0.878*s+21.5)", {5.0, 80.0, 2.0, 100}, 2.0, 1e-3}}) {
    SCOPED_TRACE(loop.plant);
    const TransferFunction tf = parse_transfer_function(loop.plant);
    ExperimentSettings x;
    x.sample_time = loop.sample_time;
    x.duration = loop.duration;
    SimulatedEnvironment env(Plant(tf), PidSettings{}, x);
    TunerSettings t = settings(1);
    const TuningResult r = tune(env, constant(0, 0, 0), LabelSpace::log_gain, loop.gains, t);
    const Verification& v = r.verification;
    ASSERT_TRUE(v.verified) << v.reason;
    const LoopMargins truth = loop_margins(tf, v.gains);
    ASSERT_TRUE(truth.stable);
    ASSERT_TRUE(v.evaluation.sensitivity.has_value());
    EXPECT_NEAR(v.evaluation.sensitivity->peak, truth.ms, 0.02 * truth.ms);
    ASSERT_TRUE(v.margins.has_value()) << v.margins_why_none;
    EXPECT_FALSE(v.identified_model.empty());
    EXPECT_TRUE(v.margins->stable);
    EXPECT_NEAR(v.margins->ms, truth.ms, 0.03 * truth.ms);
    EXPECT_NEAR(v.margins->phase_margin, truth.phase_margin, 2.0);
    if (std::isfinite(truth.gain_margin))
      EXPECT_NEAR(v.margins->gain_margin, truth.gain_margin, 0.03 * truth.gain_margin);
    else
      EXPECT_GT(v.margins->gain_margin, 10.0);
    std::printf(
        "%s: Ms %.4f (response %.4f, identified %.4f), GM %.4f (identified %.4f), PM %.3f "
        "(identified %.3f)\n",
        loop.plant, truth.ms, v.evaluation.sensitivity->peak, v.margins->ms, truth.gain_margin,
        v.margins->gain_margin, truth.phase_margin, v.margins->phase_margin);
  }
}

TEST(Verification, ADivergedVerificationHasNoMarginsAndSaysWhy) {
  // 1/(s+1)^3 under P control is unstable beyond Kp = 8: Kp = 20 diverges, in learning and in
  // the verification, whose response no model is fitted to.
  ExperimentSettings x;
  x.sample_time = 0.01;
  x.duration = 30.0;
  SimulatedEnvironment env(Plant(parse_transfer_function("1/(s+1)^3")), PidSettings{}, x);
  TunerSettings t = settings(1);
  const TuningResult r = tune(env, constant(0, 0, 0), LabelSpace::log_gain, {20, 0, 0, 100}, t);
  const Verification& v = r.verification;
  ASSERT_TRUE(v.ran);
  EXPECT_FALSE(v.verified);
  EXPECT_FALSE(v.margins.has_value());
  EXPECT_TRUE(v.identified_model.empty());
  EXPECT_FALSE(v.margins_why_none.empty());
}

TEST(Verification, NotVerifiedSaysWhy) {
  // An effort bound below what every loop here needs: the initial loop itself breaks it, so no
  // gains verify.
  auto env = g1_environment();
  TunerSettings t = settings(3);
  t.safety.max_abs_u = 1e-3;
  const TuningResult r = tune(env, constant(0, 0, 0), LabelSpace::log_gain, {90, 3, 1, 100}, t);
  EXPECT_FALSE(r.verification.verified);
  EXPECT_NE(r.verification.reason.find("not verified: |u|"), std::string::npos)
      << r.verification.reason;
  EXPECT_FALSE(accomplished(r));
}

TEST(Abort, ASimulatedExperimentStopsAtABoundAndTheBestStays) {
  // 1/(s+1)^3 under PI control is unstable beyond Kp = 8: from Kp = 2, Kp x e^3 diverges. With
  // the default effort bound (10 x the initial peak |u|) the experiment stops where u crosses
  // it, long before the divergence limit, and counts as unsafe and diverged.
  PidSettings pid;
  ExperimentSettings x;
  x.sample_time = 0.01;
  x.duration = 30.0;
  SimulatedEnvironment env(Plant(parse_transfer_function("1/(s+1)^3")), pid, x);
  TunerSettings t = settings(4);
  t.limits.max_change_factor = 1000.0;
  t.verification.enabled = false;
  const TuningResult r = tune(env, constant(3, 0, 0), LabelSpace::log_gain, {2, 0.5, 0, 100}, t);
  int aborted = 0;
  for (std::size_t i = 0; i < r.history.size(); ++i) {
    const CycleRecord& c = r.history[i];
    if (!c.aborted) continue;
    ++aborted;
    EXPECT_TRUE(c.unsafe);
    EXPECT_FALSE(c.accepted);
    EXPECT_EQ(c.diverged, c.gains.kp > 8.0) << "cycle " << c.cycle;  // unstable: diverged too
    EXPECT_LT(r.responses[i].t.size(), requested_samples(x));        // stopped early
    int over = 0;  // it stopped as soon as the crossing was confirmed
    for (double u : r.responses[i].u) over += std::abs(u) > r.safety.max_abs_u ? 1 : 0;
    EXPECT_EQ(over, r.safety.persistence);
  }
  EXPECT_GE(aborted, 1);
  EXPECT_EQ(r.aborted_experiments, aborted);
  EXPECT_LT(r.best_gains.kp, 8.0);
  // The next experiment after an aborted one starts from the best safe gains.
  for (std::size_t i = 1; i + 1 < r.history.size(); ++i)
    if (r.history[i].aborted) {
      EXPECT_LT(r.history[i].next.kp, r.history[i].gains.kp);
    }
}

// 1/(s+1) under PI with Kp = Ki = 2 cancels the lag: the loop is 2/(s+2), y = 1 - exp(-2t),
// inside the 2 % band from ln(50)/2 = 1.956 s on.
SimulatedEnvironment first_order_environment(double duration) {
  ExperimentSettings x;
  x.sample_time = 0.01;
  x.duration = duration;
  return SimulatedEnvironment(Plant(parse_transfer_function("1/(s+1)")), PidSettings{}, x);
}

TEST(WindowGrowth, ALoopThatHasNotSettledGrowsTheLearningWindow) {
  // On 2 s the band holds only past 1.956 s, not over the last third (from 1.333 s): at the
  // stop the best runs again on 6 s (x 3), where it holds (1.956 <= 4), and learning goes on
  // there; the verification starts on 6 s and needs one experiment.
  auto env = first_order_environment(2.0);
  TunerSettings t = settings(30);
  t.settle.experiments = 4;
  const TuningResult r = tune(env, constant(0, 0, 0), LabelSpace::log_gain, {2, 2, 0, 100}, t);
  EXPECT_EQ(r.window_growths, 1);
  EXPECT_DOUBLE_EQ(r.window, 6.0);
  int grown = 0;
  for (std::size_t i = 1; i < r.history.size(); ++i) {
    const CycleRecord& c = r.history[i];
    EXPECT_EQ(c.window_grown, r.history[i - 1].move == Move::grow) << "cycle " << c.cycle;
    if (!c.window_grown) continue;
    ++grown;
    EXPECT_EQ(c.gains.kp, r.history[i - 1].next.kp);  // the best again
    EXPECT_DOUBLE_EQ(r.history[i - 1].window, 2.0);
    EXPECT_DOUBLE_EQ(c.window, 6.0);
    EXPECT_DOUBLE_EQ(r.responses[i].duration, 6.0);
    EXPECT_NEAR(c.evaluation.standard.settling_time, std::log(50.0) / 2.0, 0.02);
  }
  EXPECT_EQ(grown, 1);
  EXPECT_NE(r.stop_reason, StopReason::cycles);
  EXPECT_DOUBLE_EQ(r.history.back().window, 6.0);
  EXPECT_NEAR(r.verification.evaluation.standard.settling_time, std::log(50.0) / 2.0, 0.02);
  // The best's J is the case's window's: the same as the initial experiment's on 2 s.
  EXPECT_DOUBLE_EQ(r.best_cost, r.initial_cost);
  EXPECT_TRUE(r.verification.verified) << r.verification.reason;
  EXPECT_DOUBLE_EQ(r.verification.window, 6.0);
  EXPECT_EQ(r.verification.experiments, 1);
  // Determinism: the same run again is the same run.
  auto again_env = first_order_environment(2.0);
  const TuningResult again =
      tune(again_env, constant(0, 0, 0), LabelSpace::log_gain, {2, 2, 0, 100}, t);
  ASSERT_EQ(again.history.size(), r.history.size());
  for (std::size_t i = 0; i < r.history.size(); ++i) {
    EXPECT_EQ(again.history[i].cost, r.history[i].cost);
    EXPECT_EQ(again.history[i].window, r.history[i].window);
  }
}

TEST(WindowGrowth, ASettledLoopNeverGrowsIt) {
  auto env = first_order_environment(10.0);  // settled at 1.956 s of 10
  TunerSettings t = settings(30);
  t.settle.experiments = 4;
  const TuningResult r = tune(env, constant(0.3, 0.3, 0), LabelSpace::log_gain, {2, 2, 0, 100}, t);
  EXPECT_EQ(r.window_growths, 0);
  EXPECT_DOUBLE_EQ(r.window, 10.0);
  for (const CycleRecord& c : r.history) {
    EXPECT_FALSE(c.window_grown);
    EXPECT_NE(c.move, Move::grow);
    EXPECT_DOUBLE_EQ(c.window, 10.0);
  }
  // Off, or without a verification, the window never grows either.
  auto short_env = first_order_environment(2.0);
  t.verification.grow_learning_window = false;
  EXPECT_EQ(
      tune(short_env, constant(0, 0, 0), LabelSpace::log_gain, {2, 2, 0, 100}, t).window_growths,
      0);
  t.verification.grow_learning_window = true, t.verification.enabled = false;
  EXPECT_EQ(
      tune(short_env, constant(0, 0, 0), LabelSpace::log_gain, {2, 2, 0, 100}, t).window_growths,
      0);
}

TEST(WindowGrowth, G1LearnsTheTailAndItsVerifiedOvershootFalls) {
  // G1 from (90, 3, 1) with the shipped policy: learned on its 2 s window alone, the loop crawls
  // to 1.0 at the window's end and overshoots on the long verification window; learning on the
  // grown window sees that tail.
  const TuningCase tc = load_case(std::filesystem::path(USLC_SOURCE_DIR) / "cases/g1-paper.toml");
  RunCaseOptions o;
  o.policy_path = std::filesystem::path(USLC_SOURCE_DIR) / "models/uslc-policy.json";
  double overshoot[2] = {};
  for (const bool grow : {false, true}) {
    o.adjust_tuner = [grow](TunerSettings& t) { t.verification.grow_learning_window = grow; };
    const TuningResult r = run_case(tc, o).result;
    EXPECT_EQ(r.window_growths > 0, grow);
    ASSERT_TRUE(r.verification.verified) << r.verification.reason;
    overshoot[grow] = r.verification.evaluation.standard.overshoot;
  }
  EXPECT_GT(overshoot[0], 5.0);  // the crawl (13.3 % measured, docs/TUNING.md)
  EXPECT_LT(overshoot[1], overshoot[0] - 5.0);
}

TEST(CaseFile, SafetyTableAndTheOldKey) {
  const std::string base =
      "[plant]\ntransfer_function = \"1/(s+1)\"\n[controller]\nkp = 1\nki = 1\nkd = 0\n"
      "[experiment]\nduration = 5\nsample_time = 0.01\n";
  const TuningCase c = parse_case(base +
                                      "[safety]\nmax_overshoot = 0.1\ny_max = 2\nmax_abs_u = 50\n"
                                      "persistence = 4\nmax_sensitivity = 1.8\n",
                                  "t");
  EXPECT_DOUBLE_EQ(c.safety.max_overshoot, 0.1);
  EXPECT_DOUBLE_EQ(c.safety.y_max, 2.0);
  EXPECT_DOUBLE_EQ(c.safety.max_abs_u, 50.0);
  EXPECT_EQ(c.safety.persistence, 4);
  EXPECT_DOUBLE_EQ(c.learning.max_sensitivity, 1.8);
  EXPECT_DOUBLE_EQ(
      parse_case(base + "[learning]\nmax_sensitivity = 1.7\n", "t").learning.max_sensitivity, 1.7);
  EXPECT_THROW(
      parse_case(base + "[learning]\nmax_sensitivity = 1.7\n[safety]\nmax_sensitivity = 1.8\n",
                 "t"),
      std::invalid_argument);
  EXPECT_THROW(parse_case(base + "[safety]\ny_min = 2\ny_max = 1\n", "t"), std::invalid_argument);
  EXPECT_THROW(parse_case(base + "[safety]\nmax_overshot = 0.1\n", "t"), std::invalid_argument);
  EXPECT_THROW(parse_case(base + "[learning]\nverify_max_window = 0.5\n", "t"),
               std::invalid_argument);
}

}  // namespace
}  // namespace uslc

namespace uslc {
namespace {

// Issue 20: measurement noise alone (1 % and 3 % of the step) neither aborts an experiment
// nor breaks a constraint that the noise-free experiment keeps: the bounds from the initial
// loop, and an overshoot bound 2 % above the loop's own (the overshoot is read denoised, and
// breaks a bound only by more than 3 of its standard errors).
TEST(Safety, NoiseAloneNeitherAbortsNorBreaksAConstraint) {
  auto clean = g1_environment();
  const PidGains initial{90, 3, 1, 100};
  const StepResponse first = clean.run(initial);
  const TunerSettings tuning = settings(1);  // the evaluator keeps a reference to it
  const Evaluator reader(clean, tuning);
  const SafetyLimits defaults = resolve_safety(
      {}, first, reader.evaluate(first, initial).evaluation, clean.controller(), clean.settings());
  for (const PidGains& gains : {initial, PidGains{45, 6, 2, 100}, PidGains{6, 15, 6, 100}}) {
    SafetyLimits limits = defaults;
    const StepEvaluation quiet = reader.evaluate(clean.run(gains), gains).evaluation;
    limits.max_overshoot = quiet.standard.overshoot / 100.0 + 0.02;
    for (const double noise : {0.01, 0.03}) {
      for (std::uint64_t seed = 1; seed <= 5; ++seed) {
        ExperimentSettings x = clean.settings();
        x.noise_std = noise, x.noise_seed = seed;
        SimulatedEnvironment env(Plant(kG1), clean.controller(), x);
        env.set_abort_limits(limits);
        const StepResponse r = env.run(gains);
        const StepEvaluation e = reader.evaluate(r, gains).evaluation;
        EXPECT_TRUE(e.denoised);
        EXPECT_FALSE(r.aborted) << gains.kp << " noise " << noise << " seed " << seed;
        EXPECT_EQ(safety_violation(r, e, limits), "")
            << gains.kp << " noise " << noise << " seed " << seed;
        // And the noise hides no real breach: a limit 5 noise std below the loop's overshoot.
        SafetyLimits tight = limits;
        tight.max_overshoot = quiet.standard.overshoot / 100.0 - 5.0 * noise;
        EXPECT_NE(safety_violation(r, e, tight), "")
            << gains.kp << " noise " << noise << " seed " << seed << " overshoot "
            << quiet.standard.overshoot;
      }
    }
  }
}

}  // namespace
}  // namespace uslc
