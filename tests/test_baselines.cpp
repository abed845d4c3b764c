// The baselines (black-box over experiments, tuning rules from an FOPDT fit, MIT-rule MRAC):
// analytic truths of the rules and the fit, improvement on G1 within the budget, error paths.

#include <gtest/gtest.h>

#include <cmath>

#include "support/analytic.hpp"
#include "uslc/baselines/black_box.hpp"
#include "uslc/baselines/mrac.hpp"
#include "uslc/baselines/tuning_rules.hpp"
#include "uslc/methods/case_runner.hpp"
#include "uslc/tuning/process_environment.hpp"

namespace uslc {
namespace {

TuningCase g1_case(int cycles) {
  TuningCase tc = load_case(std::filesystem::path(USLC_SOURCE_DIR) / "cases/g1-paper.toml");
  tc.learning.cycles = cycles;
  return tc;
}

TEST(TuningRules, FormulasOnAnExactFopdt) {
  const FopdtModel m{2.0, 5.0, 1.0, 0.0};  // 2 e^{-s}/(5s+1)
  const PidGains zn = rule_gains(TuningRule::ziegler_nichols, m, 50.0);
  EXPECT_NEAR(zn.kp, 1.2 * 5.0 / 2.0, 1e-12);    // 1.2 T/(K L)
  EXPECT_NEAR(zn.ki, 3.0 / 2.0, 1e-12);          // Ti = 2 L
  EXPECT_NEAR(zn.kd, 3.0 * 0.5, 1e-12);          // Td = L/2
  EXPECT_EQ(zn.n, 50.0);
  const PidGains simc = rule_gains(TuningRule::simc, m, 50.0);
  EXPECT_NEAR(simc.kp, 5.0 / (2.0 * 2.0), 1e-12);  // T/(K (tc + L)), tc = L
  EXPECT_NEAR(simc.ki, 1.25 / 5.0, 1e-12);          // Ti = min(T, 4 (tc + L)) = T
  EXPECT_EQ(simc.kd, 0.0);
  const PidGains amigo = rule_gains(TuningRule::amigo, m, 50.0);
  EXPECT_NEAR(amigo.kp, (0.2 + 0.45 * 5.0) / 2.0, 1e-12);
  EXPECT_NEAR(amigo.kp / amigo.ki, 1.0 * (0.4 + 4.0) / (1.0 + 0.5), 1e-12);
  EXPECT_NEAR(amigo.kd / amigo.kp, 0.5 * 5.0 / (0.3 + 5.0), 1e-12);
  // SIMC's integral time switches to 4 (tc + L) for a lag-dominant plant.
  EXPECT_NEAR(rule_gains(TuningRule::simc, {1.0, 100.0, 1.0, 0.0}, 50.0).ki, 50.0 / 8.0, 1e-12);
}

TEST(TuningRules, RejectsModelsTheyCannotUse) {
  EXPECT_THROW(rule_gains(TuningRule::simc, {-1.0, 1.0, 1.0, 0.0}, 10.0), std::invalid_argument);
  EXPECT_THROW(rule_gains(TuningRule::amigo, {1.0, 0.0, 1.0, 0.0}, 10.0), std::invalid_argument);
  EXPECT_THROW(rule_gains(TuningRule::ziegler_nichols, {1.0, 1.0, 0.0, 0.0}, 10.0), std::invalid_argument);
}

//! The FOPDT fit recovers K, T, L of an exact FOPDT plant from closed-loop and open-loop data.
TEST(FopdtFit, RecoversAKnownFopdt) {
  const Plant plant(parse_transfer_function("2*exp(-0.7*s)/(3*s+1)"));
  ExperimentSettings s;
  s.duration = 30.0;
  s.sample_time = 0.01;
  s.mode = ControllerMode::discrete;
  PidSettings pid;
  pid.gains = {0.5, 0.2, 0.0, 100.0};
  for (bool open_loop : {false, true}) {
    s.open_loop = open_loop;
    const StepResponse r = run_step_experiment(plant, pid, s);
    const FopdtModel m = fit_fopdt(r.t, r.u, r.y);
    EXPECT_NEAR(m.gain, 2.0, 0.02) << "open loop " << open_loop;
    EXPECT_NEAR(m.time_constant, 3.0, 0.03) << "open loop " << open_loop;
    EXPECT_NEAR(m.delay, 0.7, 0.015) << "open loop " << open_loop;  // within 1.5 samples
    EXPECT_LT(m.rms_error, 1e-2);
  }
}

TEST(FopdtFit, BadInput) {
  const std::vector<double> t = uslc::test::time_grid(0.1, 2.0), zero(t.size(), 0.0);
  EXPECT_THROW(fit_fopdt(t, zero, zero), std::invalid_argument);  // the input never moves
  EXPECT_THROW(fit_fopdt(t, std::vector<double>(3, 1.0), zero), std::invalid_argument);
  std::vector<double> u(t.size(), 1.0), y = zero;
  y[5] = NAN;
  EXPECT_THROW(fit_fopdt(t, u, y), std::invalid_argument);
}

//! End to end on the exact FOPDT plant: the rule's gains are those of the true model.
TEST(TuningRules, ThroughTheEnvironmentUseTheFittedModel) {
  const Plant plant(parse_transfer_function("2*exp(-0.7*s)/(3*s+1)"));
  ExperimentSettings s;
  s.duration = 30.0;
  s.sample_time = 0.01;
  s.mode = ControllerMode::discrete;
  PidSettings pid;
  pid.gains.n = 20.0;
  SimulatedEnvironment env(plant, pid, s);
  TunerSettings t;
  t.cost.target = {0.02, 0.01, 2.0, 1.5};
  const RuleRun run = run_tuning_rule(env, TuningRule::simc, {0.5, 0.2, 0.05, 20.0}, t);
  ASSERT_TRUE(run.fitted);
  ASSERT_EQ(run.result.experiments, 2);
  EXPECT_EQ(env.experiments(), 2);
  const PidGains truth = rule_gains(TuningRule::simc, {2.0, 3.0, 0.7, 0.0}, 20.0);
  EXPECT_NEAR(run.result.history[1].gains.kp, truth.kp, 0.03 * truth.kp);
  EXPECT_NEAR(run.result.history[1].gains.ki, truth.ki, 0.03 * truth.ki);
  EXPECT_LE(run.result.best_cost, run.result.initial_cost);
}

class BlackBox : public ::testing::TestWithParam<LearningMethod> {};

//! Each black-box method improves G1's cost within 40 experiments and respects the budget.
TEST_P(BlackBox, ImprovesG1WithinItsBudget) {
  RunCaseOptions o;
  o.method = GetParam();
  const CaseRun run = run_case(g1_case(40), o);
  const TuningResult& r = run.result;
  EXPECT_LE(r.history.size(), 40u);
  EXPECT_TRUE(r.verification.ran);  // the case runner verifies every method's result
  EXPECT_EQ(r.history.size() + static_cast<std::size_t>(r.verification.experiments),
            static_cast<std::size_t>(r.experiments));
  EXPECT_EQ(r.responses.size(), r.history.size());
  EXPECT_LT(r.best_cost, (GetParam() == LearningMethod::random ? 0.9 : 0.3) * r.initial_cost)
      << to_string(GetParam());
  // The best-so-far rule: the recorded best is the minimum over non-diverged experiments.
  double best = r.history[0].cost;
  for (const auto& c : r.history) {
    if (!c.diverged) best = std::min(best, c.cost);
    EXPECT_LE(c.best_cost, r.initial_cost);
  }
  EXPECT_DOUBLE_EQ(r.best_cost, best);
}

INSTANTIATE_TEST_SUITE_P(Methods, BlackBox,
                         ::testing::Values(LearningMethod::nelder_mead, LearningMethod::bobyqa,
                                           LearningMethod::random));

TEST(BlackBox, Deterministic) {
  RunCaseOptions o;
  o.method = LearningMethod::random;
  const CaseRun a = run_case(g1_case(10), o), b = run_case(g1_case(10), o);
  ASSERT_EQ(a.result.history.size(), b.result.history.size());
  for (std::size_t i = 0; i < a.result.history.size(); ++i)
    EXPECT_EQ(a.result.history[i].gains.kp, b.result.history[i].gains.kp);
}

//! A local optimiser that converges before the budget stops ("stalled"); with restarts it starts
//! again from its best with the initial step until the budget is spent, and never loses the best.
TEST(BlackBox, RestartsSpendTheBudgetFromTheBest) {
  for (const BlackBoxMethod m : {BlackBoxMethod::nelder_mead, BlackBoxMethod::bobyqa}) {
    TuningCase tc = g1_case(300);
    TunerSettings t = make_tuner_settings(tc);
    t.threshold = 0.0, t.stop_when_target_met = false;
    const auto run = [&](int restarts) {
      SimulatedEnvironment env(make_plant(tc), make_controller(tc), make_experiment(tc));
      BlackBoxOptions o;
      o.restarts = restarts;
      return tune_black_box(env, m, make_controller(tc).gains, t, o);
    };
    const TuningResult once = run(0), twice = run(1), always = run(-1);
    ASSERT_EQ(once.stop_reason, StopReason::stalled) << "G1 converges well within 300 experiments";
    ASSERT_LT(once.experiments, 300);
    // The first run is the same; a restart only adds experiments after it.
    ASSERT_GT(twice.experiments, once.experiments);
    for (int i = 0; i < once.experiments; ++i)
      EXPECT_EQ(twice.history[static_cast<std::size_t>(i)].gains.kp, once.history[static_cast<std::size_t>(i)].gains.kp);
    EXPECT_LE(twice.best_cost, once.best_cost);
    EXPECT_EQ(always.experiments, 300);
    EXPECT_EQ(always.stop_reason, StopReason::cycles);
    EXPECT_LE(always.best_cost, twice.best_cost);
    // The restart's first experiment is a step from the best so far, not from the initial gains.
    const CycleRecord& next = twice.history[static_cast<std::size_t>(once.experiments)];
    EXPECT_NEAR(std::abs(std::log(next.gains.kp / once.best_gains.kp)) + std::abs(std::log(next.gains.ki / once.best_gains.ki)) +
                    std::abs(std::log(next.gains.kd / once.best_gains.kd)),
                BlackBoxOptions{}.initial_step, 1e-9);
  }
  BlackBoxOptions bad;
  bad.restarts = -2;
  EXPECT_THROW(bad.validate(), std::invalid_argument);
}

TEST(BlackBox, ErrorPaths) {
  const TuningCase tc = g1_case(10);
  SimulatedEnvironment env(make_plant(tc), make_controller(tc), make_experiment(tc));
  const TunerSettings t = make_tuner_settings(tc);
  try {
    tune_black_box(env, BlackBoxMethod::bobyqa, {1.0, 0.0, 1.0, 100.0}, t);
    FAIL() << "expected a throw";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("ki"), std::string::npos) << e.what();
  }
  BlackBoxOptions bad;
  bad.box_decades = 0.0;
  EXPECT_THROW(tune_black_box(env, BlackBoxMethod::nelder_mead, {1, 1, 1, 100}, t, bad), std::invalid_argument);
  TunerSettings no_budget = t;
  no_budget.max_cycles = 0;
  EXPECT_THROW(tune_black_box(env, BlackBoxMethod::random, {1, 1, 1, 100}, no_budget), std::invalid_argument);
  EXPECT_EQ(env.experiments(), 0);  // nothing ran
}

//! The reference model meets the target it was built from (analytic second-order step).
TEST(Mrac, ReferenceModelMeetsTheTarget) {
  TunerSettings t;
  t.cost.target = {0.05, 0.01, 0.8, 0.5};
  const ReferenceModel m = reference_model(t);
  const auto y = [&](double time) { return uslc::test::second_order(m.damping, m.frequency, time); };
  EXPECT_NEAR(uslc::test::first_crossing(y, 1.0, 0.0, 0.8 * 1.5), 0.8, 1e-9);  // paper rise: first reach of y*
  const double wd = m.frequency * std::sqrt(1.0 - m.damping * m.damping);
  EXPECT_NEAR(y(std::acos(-1.0) / wd) - 1.0, 0.05, 1e-9);  // peak overshoot
}

TEST(Mrac, ImprovesAndKeepsTheBest) {
  const Plant plant(parse_transfer_function("1/(s+1)^2"));
  ExperimentSettings s;
  s.duration = 15.0;
  s.sample_time = 0.01;
  PidSettings pid;
  SimulatedEnvironment env(plant, pid, s);
  TunerSettings t;
  t.max_cycles = 30;
  t.threshold = 0.0;
  t.stop_when_target_met = false;
  t.cost.target = {0.02, 0.01, 2.0, 1.5};
  const TuningResult r = tune_mrac(env, {0.3, 0.1, 0.05, 20.0}, t);
  EXPECT_LE(r.experiments, 30);
  EXPECT_LT(r.best_cost, 0.7 * r.initial_cost);
  MracOptions bad;
  bad.adaptation_gain = -1.0;
  EXPECT_THROW(tune_mrac(env, {0.3, 0.1, 0.05, 20.0}, t, bad), std::invalid_argument);
}

#ifdef USLC_PLANT_PROCESS
//! The baselines run through any Environment: an external plant program (docs/PROTOCOL.md)
//! gives the same experiments, hence the same result, as the simulation of the same plant.
TEST(Baselines, RunThroughAnExternalProcess) {
  const TuningCase tc = g1_case(15);
  const TunerSettings t = make_tuner_settings(tc);
  const PidGains initial = make_controller(tc).gains;
  ProcessOptions po;
  po.argv = {USLC_PLANT_PROCESS, "--plant", "8/(s^2+0.878*s+21.5)"};
  for (int method = 0; method < 2; ++method) {
    SimulatedEnvironment sim(make_plant(tc), make_controller(tc), make_experiment(tc));
    ProcessEnvironment peer(po, make_controller(tc), make_experiment(tc));
    const TuningResult a = method == 0 ? tune_black_box(sim, BlackBoxMethod::nelder_mead, initial, t)
                                       : tune_by_rule(sim, TuningRule::amigo, initial, t);
    const TuningResult b = method == 0 ? tune_black_box(peer, BlackBoxMethod::nelder_mead, initial, t)
                                       : tune_by_rule(peer, TuningRule::amigo, initial, t);
    ASSERT_EQ(a.experiments, b.experiments);
    EXPECT_EQ(peer.experiments(), b.experiments);
    EXPECT_NEAR(a.best_cost, b.best_cost, 1e-6 * a.best_cost) << "method " << method;
  }
}
#endif

TEST(CaseRunner, MissingPolicyNamesTheFile) {
  RunCaseOptions o;
  o.policy_path = "/nonexistent/policy.json";
  try {
    run_case(g1_case(5), o);
    FAIL() << "expected a throw";
  } catch (const std::exception& e) {
    EXPECT_NE(std::string(e.what()).find("/nonexistent/policy.json"), std::string::npos) << e.what();
  }
}

}  // namespace
}  // namespace uslc
