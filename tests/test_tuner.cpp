// The tuner's executor-evaluator mechanics (Algorithm 1), with simple predictors whose effect is
// known, on simulated plants.

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>

#include "uslc/training/expert.hpp"
#include "uslc/methods/case_runner.hpp"
#include "uslc/tuning/tuner.hpp"

namespace uslc {
namespace {

const TransferFunction kG1 = parse_transfer_function("8/(s^2+0.878*s+21.5)");

SimulatedEnvironment g1_environment() {
  PidSettings pid;
  pid.gains.n = 100;
  ExperimentSettings s;
  s.sample_time = 1e-3;
  s.duration = 2.0;
  return SimulatedEnvironment(Plant(kG1), pid, s);
}

TunerSettings settings(int cycles) {
  TunerSettings t;
  t.max_cycles = cycles;
  t.threshold = 0.0;  // run every cycle unless the target is met
  t.stop_when_target_met = false;
  t.max_sensitivity = 0.0;  // the mechanics alone; the robustness check has its own tests
  t.model.proposals = 0;    // and so have the model proposals
  // and the safety frame (test_safe_experiments.cpp): no stop before the budget, no
  // verification, constraints that nothing here breaks.
  t.settle.experiments = 0;
  t.verification.enabled = false;
  t.safety.max_overshoot = 1e6;
  t.safety.max_abs_u = 1e300;
  return t;
}

//! Always proposes the same multiplicative move.
Predictor constant(double dkp, double dki, double dkd) {
  return [=](std::span<const double, kFeatureCount>, std::span<double, 3> out) {
    out[0] = dkp, out[1] = dki, out[2] = dkd;
  };
}

TEST(Tuner, BestIsNeverWorseThanInitialAndCostsAreMonotone) {
  auto env = g1_environment();
  // A move that makes G1's loop worse (less damping), then the refinement, with the robustness
  // check on and off: the best is the lowest cost among the first and the eligible candidates.
  for (const double ms_limit : {0.0, 2.0}) {
    TunerSettings t = settings(30);
    t.max_sensitivity = ms_limit;
    const TuningResult r = tune(env, constant(0.0, 1.0, -1.0), LabelSpace::log_gain, {90, 3, 1, 100}, t);
    EXPECT_LE(r.best_cost, r.initial_cost);
    double best = INFINITY;
    bool best_too_sensitive = false;
    int improvements = 0;  // robust candidates accepted for a lower cost: the rule below ran
    for (const auto& c : r.history) {
      if (ms_limit == 0.0) {
        EXPECT_FALSE(c.too_sensitive);
      }
      if (c.accepted) {
        // Better: lower cost, or robust where the best was not (a robust candidate ranks first).
        if (c.cycle > 0 && !best_too_sensitive) {
          EXPECT_FALSE(c.too_sensitive);
        }
        if (c.cycle > 0 && best_too_sensitive == c.too_sensitive && !c.too_sensitive) {
          EXPECT_LT(c.cost, best);
          ++improvements;
        }
        best = c.cost;
        best_too_sensitive = c.too_sensitive;
      } else if (!c.diverged && !c.too_sensitive && !best_too_sensitive) {
        EXPECT_GE(c.cost, best);  // a robust candidate is rejected only for its cost
      }
      EXPECT_DOUBLE_EQ(c.best_cost, best);  // the evaluator keeps the best
    }
    EXPECT_EQ(r.experiments, static_cast<int>(r.history.size()));
    EXPECT_EQ(r.responses.size(), r.history.size());
    EXPECT_GE(improvements, 1) << "ms_limit " << ms_limit;
  }
}

TEST(Tuner, RejectionHalvesTheStepAndReturnsToTheBest) {
  auto env = g1_environment();
  const TuningResult r = tune(env, constant(0.0, 1.0, -1.0), LabelSpace::log_gain, {90, 3, 1, 100}, settings(6));
  ASSERT_EQ(r.history.size(), 6u);
  int rejections = 0;
  for (std::size_t i = 1; i + 1 < r.history.size(); ++i) {  // the last cycle proposes nothing
    const auto& c = r.history[i];
    if (!c.accepted && c.move == Move::policy) {
      ++rejections;
      EXPECT_DOUBLE_EQ(c.step, r.history[i - 1].step * 0.5);
      // The next candidate starts again from the best gains.
      EXPECT_NEAR(std::log(c.next.ki / r.best_gains.ki), c.step, 1e-12);
    }
  }
  // Less damping on G1 is worse: the policy's move is rejected at least once, so the rule above
  // was exercised.
  EXPECT_GE(rejections, 1);
}

TEST(Tuner, MoreDampingIsAcceptedAndImprovesG1) {
  auto env = g1_environment();
  // Raising Kd damps G1's loop from (90, 3, 1): the tuner should accept and lower the cost.
  TunerSettings t = settings(10);
  t.policy.initial_step = 0.5;
  const TuningResult r = tune(env, constant(0.0, 0.0, 1.0), LabelSpace::log_gain, {90, 3, 1, 100}, t);
  EXPECT_TRUE(r.history[1].accepted);
  EXPECT_LT(r.best_cost, 0.8 * r.initial_cost);
  EXPECT_GT(r.best_gains.kd, 1.0);
}

TEST(Tuner, ChangeLimitsAndBoundsHold) {
  auto env = g1_environment();
  TunerSettings t = settings(8);
  t.limits.max_change_factor = 1.5;
  t.limits.max = {200, 50, 5, 0};
  const TuningResult r = tune(env, constant(5.0, 5.0, 5.0), LabelSpace::log_gain, {90, 3, 1, 100}, t);
  double highest_kp = 0.0;
  for (const auto& c : r.history) {
    EXPECT_LE(c.next.kp, 200.0);
    EXPECT_LE(c.next.kd, 5.0);
    highest_kp = std::max(highest_kp, c.next.kp);
  }
  EXPECT_EQ(highest_kp, 200.0);  // the bound was reached: it held a proposal, not a test point
  // From the best gains, each move is at most x1.5.
  EXPECT_LE(r.history[0].next.kp, 90 * 1.5 + 1e-9);
}

TEST(Tuner, StopsAtThresholdAndOnStall) {
  {
    auto env = g1_environment();
    TunerSettings t = settings(20);
    t.threshold = 1e9;  // met by the initial experiment
    const TuningResult r = tune(env, constant(0, 0, 0), LabelSpace::log_gain, {90, 3, 1, 100}, t);
    EXPECT_TRUE(r.converged);
    EXPECT_EQ(r.stop_reason, StopReason::threshold);
    EXPECT_EQ(r.experiments, 1);
    EXPECT_EQ(r.history.back().move, Move::hold);  // learning has stopped: no next move
  }
  {
    auto env = g1_environment();
    TunerSettings t = settings(100);
    t.policy.explore = false;
    t.policy.min_step = 0.1;
    const TuningResult r = tune(env, constant(0.0, 1.0, -1.0), LabelSpace::log_gain, {90, 3, 1, 100}, t);
    EXPECT_FALSE(r.converged);
    EXPECT_EQ(r.stop_reason, StopReason::stalled);
    EXPECT_LT(r.experiments, 10);
  }
}

TEST(Tuner, ExploresSingleGainsWhenThePolicyFails) {
  auto env = g1_environment();
  // A useless policy (always the worsening move): single-gain probes still find better gains.
  TunerSettings t = settings(40);
  t.refinement = TunerSettings::Refinement::probes;
  const TuningResult r = tune(env, constant(0.0, 1.0, -1.0), LabelSpace::log_gain, {90, 3, 1, 100}, t);
  bool explored = false;
  for (const auto& c : r.history) explored |= c.move == Move::explore;
  EXPECT_TRUE(explored);
  EXPECT_LT(r.best_cost, 0.9 * r.initial_cost);
}

TEST(Tuner, RefinesWithALocalOptimiserWhenThePolicyFails) {
  // The same useless policy: after its line search fails, Nelder-Mead and BOBYQA (ask/tell
  // over experiments) or the least-squares trust region take over; each improves G1 well beyond
  // the probes' 10 %, repeatably, and a run stopped in the middle of a refinement ends cleanly
  // (the optimiser thread is joined). The residuals the least-squares model fits have J as
  // their norm, experiment by experiment.
  for (auto method : {TunerSettings::Refinement::nelder_mead, TunerSettings::Refinement::bobyqa,
                      TunerSettings::Refinement::least_squares}) {
    TunerSettings t = settings(60);
    t.refinement = method;
    auto env = g1_environment();
    const TuningResult r = tune(env, constant(0.0, 1.0, -1.0), LabelSpace::log_gain, {90, 3, 1, 100}, t);
    int refined = 0;
    for (const auto& c : r.history) {
      refined += c.move == Move::refine;
      // Each refinement record names its refiner: least-squares starts, its restarts are
      // Nelder-Mead; the NLopt refinements name themselves.
      if (c.move == Move::refine) {
        if (method == TunerSettings::Refinement::bobyqa) EXPECT_EQ(c.refiner, Refiner::bobyqa);
        else if (method == TunerSettings::Refinement::nelder_mead) EXPECT_EQ(c.refiner, Refiner::nelder_mead);
        else EXPECT_TRUE(c.refiner == Refiner::least_squares || c.refiner == Refiner::nelder_mead)
            << to_string(c.refiner);
      } else {
        EXPECT_EQ(c.refiner, Refiner::none);
      }
      const auto res = tuning_residuals(c.evaluation, t, 2.0, 1.0);
      EXPECT_NEAR(std::hypot(std::hypot(res[0], res[1]), std::hypot(res[2], res[3])), c.cost,
                  1e-12 * (1.0 + c.cost));
    }
    EXPECT_GT(refined, 20);
    if (method == TunerSettings::Refinement::least_squares) {
      const auto first = std::find_if(r.history.begin(), r.history.end(),
                                      [](const CycleRecord& c) { return c.move == Move::refine; });
      ASSERT_NE(first, r.history.end());
      EXPECT_EQ(first->refiner, Refiner::least_squares);
    }
    EXPECT_LT(r.best_cost, 0.3 * r.initial_cost);
    EXPECT_EQ(r.experiments, 60);
    auto again = g1_environment();
    const TuningResult r2 = tune(again, constant(0.0, 1.0, -1.0), LabelSpace::log_gain, {90, 3, 1, 100}, t);
    ASSERT_EQ(r2.history.size(), r.history.size());
    for (std::size_t i = 0; i < r.history.size(); ++i)
      EXPECT_EQ(r2.history[i].cost, r.history[i].cost) << "cycle " << i;
  }
}

// After the first refinement has converged the tuner starts once more from the best with Kd
// times the factor and Kp, Ki times theirs (within the per-cycle change limit), then goes on
// from the better of the two
// descents: the record of that start says "restart", the best so far never rises, the result is
// the lowest eligible cost of the run, and without a factor (or without D) there is no restart.
TEST(Tuner, SecondDescentStartsFromTheBestWithMoreDerivative) {
  for (const double factor : {0.0, 4.0, 10.0}) {
    for (const double kd : {0.0, 1.0}) {
      TunerSettings t = settings(100);
      t.descents.count = 2;  // the later descents: Tuner.LaterDescentsStartFromThePreviousDescentsBest
      t.descents.kd_factor = factor;
      const double pi_factor = factor == 10.0 ? 1.0 : 1.5;
      t.descents.pi_factor = pi_factor;
      auto env = g1_environment();
      const TuningResult r =
          tune(env, constant(0.0, 1.0, -1.0), LabelSpace::log_gain, {90, 3, kd, 100}, t);
      int restarts = 0;
      double lowest = INFINITY;
      for (std::size_t i = 0; i < r.history.size(); ++i) {
        const CycleRecord& c = r.history[i];
        if (!c.diverged && !c.too_sensitive) lowest = std::min(lowest, c.cost);
        EXPECT_DOUBLE_EQ(c.best_cost, lowest) << "cycle " << i;
        if (c.move != Move::restart) continue;
        ++restarts;
        // From the best so far: P, I and D raised by their factors up to the change limit.
        const auto best = std::find_if(r.history.begin(), r.history.begin() + static_cast<long>(i) + 1,
                                       [&](const CycleRecord& h) { return h.accepted && h.cost == c.best_cost; });
        ASSERT_NE(best, r.history.end());
        EXPECT_NEAR(c.next.kp / best->gains.kp, pi_factor, 1e-12);
        EXPECT_NEAR(c.next.ki / best->gains.ki, pi_factor, 1e-12);
        EXPECT_NEAR(c.next.kd / best->gains.kd, std::min(factor, t.limits.max_change_factor), 1e-12);
        ASSERT_LT(i + 1, r.history.size());
        EXPECT_EQ(r.history[i + 1].gains.kd, c.next.kd);  // the next experiment runs it
      }
      EXPECT_EQ(restarts, factor > 0.0 && kd > 0.0 ? 1 : 0) << "factor " << factor << ", Kd " << kd;
      EXPECT_DOUBLE_EQ(r.best_cost, lowest);
    }
  }
  TunerSettings bad = settings(10);
  bad.descents.kd_factor = -1.0;
  auto env = g1_environment();
  EXPECT_THROW(tune(env, constant(0, 0, 0), LabelSpace::log_gain, {1, 1, 1, 100}, bad), std::invalid_argument);
  bad.descents.kd_factor = 4.0;
  bad.descents.pi_factor = 0.0;
  EXPECT_THROW(tune(env, constant(0, 0, 0), LabelSpace::log_gain, {1, 1, 1, 100}, bad), std::invalid_argument);
  bad.descents.pi_factor = 1.5;
  bad.descents.count = 0;
  EXPECT_THROW(tune(env, constant(0, 0, 0), LabelSpace::log_gain, {1, 1, 1, 100}, bad), std::invalid_argument);
}

TEST(Tuner, LaterDescentsStartFromThePreviousDescentsBest) {
  // descents - 1 restarts, each once the previous descent's refinement has converged, from that
  // descent's own best (its lowest robust J since its start) with the start factors; 1 turns
  // them off. The records' best_cost stays the best of all experiments.
  for (const int descents : {1, 2, 4, 6}) {
    TunerSettings t = settings(300);
    t.descents.count = descents;
    auto env = g1_environment();
    const TuningResult r = tune(env, constant(0.0, 1.0, -1.0), LabelSpace::log_gain, {90, 3, 1, 100}, t);
    int restarts = 0, losing = 0;  // losing: restarts from a descent that did not win
    std::size_t segment = 0;  // the first experiment of the current descent
    double lowest = INFINITY;
    for (std::size_t i = 0; i < r.history.size(); ++i) {
      const CycleRecord& c = r.history[i];
      if (!c.diverged && !c.too_sensitive) lowest = std::min(lowest, c.cost);
      EXPECT_DOUBLE_EQ(c.best_cost, lowest) << "cycle " << i;
      if (c.move != Move::restart) continue;
      ++restarts;
      const CycleRecord* own = nullptr;
      for (std::size_t k = segment; k <= i; ++k) {
        const CycleRecord& h = r.history[k];
        if (!h.diverged && !h.too_sensitive && (!own || h.cost < own->cost)) own = &h;
      }
      ASSERT_NE(own, nullptr);
      EXPECT_NEAR(c.next.kd / own->gains.kd, t.descents.kd_factor, 1e-12) << "cycle " << i;
      EXPECT_NEAR(c.next.kp / own->gains.kp, t.descents.pi_factor, 1e-12) << "cycle " << i;
      EXPECT_NEAR(c.next.ki / own->gains.ki, t.descents.pi_factor, 1e-12) << "cycle " << i;
      ASSERT_GT(i, 0u);
      EXPECT_EQ(r.history[i - 1].move, Move::refine) << "descents " << descents << ", cycle " << i;
      segment = i + 1;
      losing += own->cost > c.best_cost;
    }
    // On G1 every descent converges well within 300 experiments: all of them run; the third and
    // later start where a losing descent ended, not from the best so far.
    EXPECT_EQ(restarts, descents - 1) << "descents " << descents;
    EXPECT_EQ(losing, std::max(0, descents - 2)) << "descents " << descents;
  }
}

TEST(Tuner, DivergingCandidatesAreFailedCycles) {
  // 1/(s+1)^3 under P control is unstable beyond Kp = 8: pushing Kp up from 2 by e^5 (then
  // e^2.5, ...) gives diverging experiments, which must never be accepted.
  PidSettings pid;
  ExperimentSettings s;
  s.sample_time = 0.01;
  s.duration = 30.0;
  s.divergence_limit = 100.0;
  SimulatedEnvironment env(Plant(parse_transfer_function("1/(s+1)^3")), pid, s);
  TunerSettings t = settings(6);
  t.limits.max_change_factor = 1000.0;
  t.filter.enabled = false;  // what happens beneath the safety filter, which would refuse them
  const TuningResult r = tune(env, constant(5, 0, 0), LabelSpace::log_gain, {2, 0.5, 0, 100}, t);
  int diverged = 0;
  for (const auto& c : r.history) {
    if (c.diverged) {
      ++diverged;
      EXPECT_FALSE(c.accepted) << "cycle " << c.cycle;
    }
  }
  EXPECT_GE(diverged, 2);
  EXPECT_LE(r.best_cost, r.initial_cost);
  EXPECT_LT(r.best_gains.kp, 8.0);
}

TEST(Tuner, RelearnsAfterAPlantChange) {
  PidSettings pid;
  pid.gains.n = 100;
  ExperimentSettings s;
  s.sample_time = 1e-3;
  s.duration = 2.0;
  SimulatedEnvironment env(Plant(kG1), pid, s);
  TunerSettings t = settings(3);
  t.monitor_experiments = 6;
  t.relearn_tolerance = 0.5;
  int calls = 0;
  // After the first learning episode the plant's gain drops tenfold: the cost degrades.
  const TuningResult r = tune(env, constant(0, 0, 0.2), LabelSpace::log_gain, {90, 3, 1, 100}, t,
                              [&](const CycleRecord&) {
                                if (++calls == 4) env.set_plant(Plant(parse_transfer_function("0.8/(s^2+0.878*s+21.5)")));
                              });
  EXPECT_GE(r.relearn_events, 1);
  bool saw_relearn = false;
  for (const auto& c : r.history) saw_relearn |= c.phase == Phase::relearn;
  EXPECT_TRUE(saw_relearn);
}

TEST(Tuner, RejectsInvalidSettings) {
  auto env = g1_environment();
  TunerSettings t;
  t.max_cycles = 0;
  EXPECT_THROW(tune(env, constant(0, 0, 0), LabelSpace::log_gain, {1, 1, 1, 100}, t), std::invalid_argument);
  t = {};
  t.policy.alpha = 2;
  EXPECT_THROW(tune(env, constant(0, 0, 0), LabelSpace::log_gain, {1, 1, 1, 100}, t), std::invalid_argument);
  EXPECT_THROW(tune(env, Predictor{}, LabelSpace::log_gain, {1, 1, 1, 100}, TunerSettings{}), std::invalid_argument);
  t = {};
  t.model.proposals = -1;
  EXPECT_THROW(tune(env, constant(0, 0, 0), LabelSpace::log_gain, {1, 1, 1, 100}, t), std::invalid_argument);
  for (double margin : {0.0, 1.5, std::nan("")}) {
    t = {};
    t.model.ms_margin = margin;
    EXPECT_THROW(tune(env, constant(0, 0, 0), LabelSpace::log_gain, {1, 1, 1, 100}, t), std::invalid_argument);
  }
}

//! ah-lags-n2: 1/(s+1)^2, an analog PID sampled at 0.02 s, its targets and initial gains.
SimulatedEnvironment lags_environment() {
  PidSettings pid;
  pid.gains.n = 10;
  ExperimentSettings s;
  s.sample_time = 0.02;
  s.duration = 30.0;
  return SimulatedEnvironment(Plant(parse_transfer_function("1/(s+1)^2")), pid, s);
}
const PidGains kLagsInitial{0.3, 0.3, 0.06, 10};

TunerSettings lags_settings(int cycles) {
  TunerSettings t = settings(cycles);
  t.cost.target = {0.02, 0.01, 3.0, 2.0};
  t.cost.scale = CostScale::relative;
  t.max_sensitivity = 2.0;
  t.model.proposals = TunerSettings{}.model.proposals;
  return t;
}

// The plant is in the identified model's class: its first experiment identifies it, and the
// model's gains, walked to within the change limit, come within 5 % of the model optimisation's
// J (0.005481, docs/BENCHMARKS.md) in a few experiments; a constant-zero policy adds nothing.
TEST(Tuner, ModelProposalsReachTheOptimumOfAPlantOfTheirClass) {
  auto env = lags_environment();
  const TunerSettings t = lags_settings(8);
  const TuningResult r = tune(env, constant(0, 0, 0), LabelSpace::log_gain, kLagsInitial, t);
  ASSERT_EQ(r.history.front().move, Move::model);
  int first_within = -1;
  PidGains best = kLagsInitial;
  const double f = t.limits.max_change_factor * (1 + 1e-12);
  for (const auto& c : r.history) {
    if (first_within < 0 && c.cost <= 1.05 * 0.005481) first_within = c.cycle;
    if (c.accepted) best = c.gains;
    if (c.move != Move::model) continue;
    // Each proposal is within the change limit of the best or, on the way, of the last one.
    const auto within = [&](const PidGains& from) {
      return c.next.kp <= f * from.kp && c.next.kp * f >= from.kp && c.next.ki <= f * from.ki &&
             c.next.ki * f >= from.ki && c.next.kd <= f * from.kd && c.next.kd * f >= from.kd;
    };
    EXPECT_TRUE(within(best) || within(c.gains)) << "cycle " << c.cycle;
  }
  EXPECT_GE(first_within, 1);
  EXPECT_LE(first_within, 5);
}

//! An environment without a model: the tuner must not need one.
class ModelFreeEnvironment final : public Environment {
 public:
  explicit ModelFreeEnvironment(SimulatedEnvironment inner) : inner_(std::move(inner)) {}
  StepResponse run(const PidGains& g) override { return inner_.run(g); }
  const ExperimentSettings& settings() const override { return inner_.settings(); }
  const PidSettings& controller() const override { return inner_.controller(); }
  std::string describe() const override { return "model-free " + inner_.describe(); }

 private:
  SimulatedEnvironment inner_;
};

TEST(Tuner, ModelProposalsNeverReadTheEnvironmentsModel) {
  const TunerSettings t = lags_settings(12);
  auto simulated = lags_environment();
  ModelFreeEnvironment model_free(lags_environment());
  const Predictor policy = constant(0.1, 0.1, 0.2);
  const TuningResult a = tune(simulated, policy, LabelSpace::log_gain, kLagsInitial, t);
  const TuningResult b = tune(model_free, policy, LabelSpace::log_gain, kLagsInitial, t);
  ASSERT_EQ(a.history.size(), b.history.size());
  for (std::size_t i = 0; i < a.history.size(); ++i) {
    EXPECT_EQ(a.history[i].move, b.history[i].move);
    EXPECT_EQ(a.history[i].next.kp, b.history[i].next.kp);
    EXPECT_EQ(a.history[i].next.kd, b.history[i].next.kd);
  }
}

TEST(Tuner, ModelProposalsCountAndTurnOff) {
  for (int proposals : {0, 1}) {
    auto env = lags_environment();
    TunerSettings t = lags_settings(10);
    t.model.proposals = proposals;
    const TuningResult r = tune(env, constant(0.1, 0.1, 0.2), LabelSpace::log_gain, kLagsInitial, t);
    const auto models = std::count_if(r.history.begin(), r.history.end(),
                                      [](const CycleRecord& c) { return c.move == Move::model; });
    EXPECT_EQ(models, proposals);
    EXPECT_EQ(r.history.front().move, proposals ? Move::model : Move::policy);
  }
}

// On a delay-dominant plant the cost's minimum is a loop that still rings (Ms > 10): without the
// robustness check the shipped policy's tune ends there; with it (the default, Ms <= 2 estimated
// from each response) the learned loop's Ms on the model is within the limit. The window
// growth is off here: a ringing best does not settle, so learning on the grown window sees the
// ringing too (Ms 1.94 without the check), and the check is what this test is about.
TEST(Tuner, RobustnessCheckKeepsTheLearnedLoopsMsWithinTheLimit) {
  const TuningCase tc = load_case(std::filesystem::path(USLC_SOURCE_DIR) / "cases/ah/ah-fopdt-t0.1.toml");
  const TransferFunction model = parse_transfer_function(*tc.plant.transfer_function);
  const double time_scale = 1.1;  // the case's T (scripts/ah-cases)
  RunCaseOptions o;
  o.policy_path = std::filesystem::path(USLC_SOURCE_DIR) / "models/uslc-policy.json";
  double ms_by_limit[2] = {};
  for (const double limit : {0.0, 2.0}) {
    o.adjust_tuner = [limit](TunerSettings& t) {
      t.max_sensitivity = limit;
      t.verification.grow_learning_window = false;
    };
    const CaseRun run = run_case(tc, o);
    ms_by_limit[limit > 0.0] = max_sensitivity(model, run.result.best_gains, time_scale, 2000);
    int accepted = 0;  // with the limit: the check below ran
    for (const auto& c : run.result.history)
      if (c.accepted && c.cycle > 0 && limit > 0.0) {
        EXPECT_FALSE(c.too_sensitive);
        ++accepted;
      }
    if (limit > 0.0) {
      EXPECT_GE(accepted, 1);
    }
  }
  EXPECT_GT(ms_by_limit[0], 5.0);
  EXPECT_LE(ms_by_limit[1], 2.0);
  EXPECT_GT(ms_by_limit[1], 1.0);
}

}  // namespace
}  // namespace uslc
