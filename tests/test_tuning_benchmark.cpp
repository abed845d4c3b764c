// The algorithms of uslc bench tuning (methods/tuning_benchmark.hpp): the reference optimisation
// on a plant of the batch against its own grid and the Ms limit, the scores, medians and targets
// of a small hand-made table with answers worked out by hand, and the error paths.

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <limits>
#include <stdexcept>
#include <vector>

#include "uslc/analysis/loop_margins.hpp"
#include "uslc/analysis/loop_sensitivity.hpp"
#include "uslc/methods/tuning_benchmark.hpp"
#include "uslc/metrics/evaluation.hpp"
#include "uslc/tuning/environment.hpp"

namespace uslc {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

BenchPlant lags_n2() {
  BenchPlant p;
  p.tuning_case = load_case(std::filesystem::path(USLC_SOURCE_DIR) / "cases/ah/ah-lags-n2.toml");
  p.time_scale = bench_time_scale(p.tuning_case);
  return p;
}

TunerSettings reference_settings(const BenchPlant& p, int evaluations) {
  TunerSettings t = make_tuner_settings(p.tuning_case);
  use_full_budget(t, evaluations);
  return t;
}

//! J of the gains on the model, evaluated here independently of the library's own path.
double model_cost(const BenchPlant& p, const Plant& plant, const TunerSettings& t,
                  const PidGains& g) {
  SimulatedEnvironment env(plant, make_controller(p.tuning_case), make_experiment(p.tuning_case));
  const StepResponse r = env.run(g);
  if (r.diverged) return kInf;
  EvaluationOptions eo;
  eo.cost = t.cost;
  const StepEvaluation e = evaluate_response(r.sampled(), eo);
  return tuning_cost(e, t, r.duration - r.t0, r.amplitude);
}

double model_ms(const BenchPlant& p, const Plant& plant, const PidGains& g) {
  return max_sensitivity(*plant.transfer_function(), g, p.time_scale, kBenchMsPointsPerDecade);
}

TEST(TuningBenchmark, TimeScaleIsTheWindowOverFifteen) {
  const BenchPlant p = lags_n2();
  EXPECT_DOUBLE_EQ(p.time_scale, 30.0 / 15.0);
}

TEST(TuningBenchmark, GridStartsAreItsLowestPointsInsideTheLimits) {
  const BenchPlant p = lags_n2();
  const Plant plant = make_plant(p.tuning_case);
  TunerSettings t = reference_settings(p, 20);
  const PidGains centre = make_controller(p.tuning_case).gains;
  t.limits.max.kp = centre.kp;  // the grid's upper half in Kp is outside
  const GridStarts grid = grid_starts(p, plant, t, centre, kReferenceQuickGridAxis);
  ASSERT_EQ(grid.any.size(), static_cast<std::size_t>(kReferenceGridKeep));
  ASSERT_FALSE(grid.robust.empty());
  EXPECT_DOUBLE_EQ(grid.lowest_cost, model_cost(p, plant, t, grid.any.front()));
  double previous = -kInf;
  for (const PidGains& g : grid.any) {
    const double j = model_cost(p, plant, t, g);
    EXPECT_GE(j, previous);  // ascending J
    previous = j;
    EXPECT_LE(g.kp, centre.kp);
    EXPECT_EQ(g.n, centre.n);
  }
  for (const PidGains& g : grid.robust) EXPECT_LE(model_ms(p, plant, g), kBenchRobustMs);
}

TEST(TuningBenchmark, ReferenceIsNoWorseThanTheGridAndRobustUnderTheMsLimit) {
  const BenchPlant p = lags_n2();
  const Plant plant = make_plant(p.tuning_case);
  const int evaluations = 20;
  const TunerSettings t = reference_settings(p, evaluations);
  const ModelReference ref = optimise_reference(p, plant, evaluations, /*quick=*/true);
  // The same grid as the reference's own global stage (centred on K_ref, deterministic).
  const PidGains centre =
      expert_reference(p, plant, true).value_or(make_controller(p.tuning_case).gains);
  const GridStarts grid = grid_starts(p, plant, t, centre, kReferenceQuickGridAxis);
  ASSERT_TRUE(std::isfinite(grid.lowest_cost));
  EXPECT_DOUBLE_EQ(ref.grid_cost, grid.lowest_cost);
  for (const PidGains& g : grid.any) EXPECT_LE(ref.cost, model_cost(p, plant, t, g));
  EXPECT_LT(ref.cost, model_cost(p, plant, t, make_controller(p.tuning_case).gains));
  EXPECT_DOUBLE_EQ(model_cost(p, plant, t, ref.gains), ref.cost);  // the gains give the J
  // The robust optimum: within the limit, its Ms and J are those of its gains, and no robust
  // start of the grid is better.
  ASSERT_TRUE(std::isfinite(ref.robust_cost));
  EXPECT_LE(ref.robust_ms, kBenchRobustMs);
  EXPECT_DOUBLE_EQ(model_ms(p, plant, ref.robust_gains), ref.robust_ms);
  EXPECT_DOUBLE_EQ(model_cost(p, plant, t, ref.robust_gains), ref.robust_cost);
  for (const PidGains& g : grid.robust) EXPECT_LE(ref.robust_cost, model_cost(p, plant, t, g));
}

TEST(TuningBenchmark, RobustOptimiseFromOutsideTheLimitsRunsNothing) {
  const BenchPlant p = lags_n2();
  const Plant plant = make_plant(p.tuning_case);
  TunerSettings t = reference_settings(p, 20);
  PidGains from = make_controller(p.tuning_case).gains;
  t.limits.max.kp = from.kp / 2;
  RobustOptimum best;
  robust_optimise(p, plant, *plant.transfer_function(), t, from, 20, best);
  EXPECT_EQ(best.cost, kInf);
  t.limits.max.kp = 1e9;
  robust_optimise(p, plant, *plant.transfer_function(), t, from, 20, best);
  EXPECT_TRUE(std::isfinite(best.cost));  // the same start inside them runs
  EXPECT_LE(best.ms, kBenchRobustMs);
}

MethodOutcome outcome(std::vector<double> trace, std::vector<double> robust_trace, double ms,
                      double robust_ms = kNaN) {
  MethodOutcome o;
  o.experiments = static_cast<int>(trace.size());
  o.final_cost = trace.back();
  o.trace = std::move(trace);
  o.robust_trace = std::move(robust_trace);
  o.ms = ms;
  o.robust_ms = robust_ms;
  return o;
}

const std::vector<LearningMethod> kTableMethods = {LearningMethod::uslc,
                                                   LearningMethod::nelder_mead,
                                                   LearningMethod::bobyqa, LearningMethod::simc};

//! Two plants, four methods; every expected number below is worked out by hand from these.
std::vector<BenchPlant> hand_made_table() {
  std::vector<BenchPlant> plants(2);
  BenchPlant& a = plants[0];
  a.tuning_case.name = "a";
  a.has_model = true;
  a.reference.cost = 1.0, a.reference.robust_cost = 1.1;
  a.outcomes = {outcome({3, 1.5, 1.04, 1.0}, {kInf, 1.5, 1.04, 1.04}, 1.5, 1.3),
                outcome({3, 2, 2, 2, 2, 2, 2, 1.2, 1.05}, {kInf, 2, 2, 2, 2, 2, 2, 1.2, 1.2}, 1.9),
                outcome({3, 2}, {3, 2}, 1.4), outcome({3, 2.5}, {3, 2.5}, 1.2)};
  BenchPlant& b = plants[1];
  b.tuning_case.name = "b";
  b.has_model = true;
  b.reference.cost = 0.5, b.reference.robust_cost = kInf;  // no robust point found
  b.outcomes = {outcome({1, 0.41}, {kInf, kInf}, 2.5),
                outcome({1, 1, 1, 1, 1, 1, 1, 1, 1, 0.4}, {1, 1, 1, 1, 1, 1, 1, 1, 1, 0.4}, 1.8),
                outcome({1, 0.9}, {1, 0.9}, 1.4), outcome({0.9, 0.9}, {0.9, 0.9}, 1.2)};
  for (auto& p : plants) score_plant(p, kTableMethods);
  return plants;
}

TEST(TuningBenchmark, ScoresOfAHandMadeTable) {
  const auto plants = hand_made_table();
  const BenchPlant& a = plants[0];
  EXPECT_EQ(a.best_known, 1.0);  // uslc's 1.0 ties the reference: the reference keeps it
  EXPECT_EQ(a.best_source, "model optimisation");
  EXPECT_EQ(a.robust_best_known, 1.04);
  EXPECT_EQ(a.robust_best_source, "uslc");
  const MethodOutcome& au = a.outcomes[0];
  EXPECT_EQ(au.to_5pct, 3);
  EXPECT_EQ(au.to_gap, 3);  // level 1 + 0.05 (3 - 1) = 1.1
  EXPECT_EQ(au.to_nm, 3);   // Nelder-Mead's final 1.05
  EXPECT_EQ(au.robust_to_5pct, 3);
  EXPECT_EQ(au.robust_to_nm, 3);  // Nelder-Mead's robust final 1.2
  EXPECT_EQ(a.outcomes[1].to_5pct, 9);
  EXPECT_EQ(a.outcomes[1].to_gap, 9);                     // 1.2 > 1.1
  EXPECT_EQ(a.outcomes[1].robust_to_5pct, std::nullopt);  // 1.2 > 1.05 * 1.04
  EXPECT_EQ(a.outcomes[3].to_5pct, std::nullopt);
  const BenchPlant& b = plants[1];
  EXPECT_EQ(b.best_known, 0.4);
  EXPECT_EQ(b.best_source, "nelder-mead");
  EXPECT_EQ(b.robust_best_known, 0.4);
  EXPECT_EQ(b.robust_best_source, "nelder-mead");
  EXPECT_EQ(b.outcomes[0].to_5pct, 2);           // 0.41 <= 0.42
  EXPECT_EQ(b.outcomes[0].to_nm, std::nullopt);  // 0.41 > 0.4
  EXPECT_EQ(b.outcomes[0].robust_to_5pct, std::nullopt);
  EXPECT_EQ(b.outcomes[1].to_5pct, 10);
}

TEST(TuningBenchmark, MediansOfAHandMadeTable) {
  const auto plants = hand_made_table();
  const std::vector<const BenchPlant*> all = {&plants[0], &plants[1]};
  const MethodMedians u = method_medians(all, 0);
  EXPECT_EQ(u.plants, 2u);
  EXPECT_EQ(u.experiments_to_5pct, 2.5);
  EXPECT_EQ(u.reached_5pct, 2);
  EXPECT_EQ(u.experiments_to_95pct_gap, 2.5);
  EXPECT_EQ(u.experiments_to_nelder_mead_final, kInf);  // one of two never got there
  EXPECT_DOUBLE_EQ(u.final_cost, 0.705);
  EXPECT_EQ(u.ms, 2.0);
  EXPECT_EQ(u.max_ms, 2.5);
  EXPECT_EQ(u.robust.plants, 2);
  EXPECT_EQ(u.robust.plants_with_robust_experiment, 1);
  EXPECT_EQ(u.robust.reached_5pct, 1);
  EXPECT_EQ(u.robust.final_cost, kInf);
  EXPECT_EQ(u.robust.ms, 1.3);
  EXPECT_EQ(method_medians(all, 1).experiments_to_5pct, 9.5);
  EXPECT_THROW(method_medians(all, 4), std::out_of_range);
}

TEST(TuningBenchmark, TargetsOfAHandMadeTable) {
  const auto plants = hand_made_table();
  const std::vector<const BenchPlant*> all = {&plants[0], &plants[1]};
  std::vector<MethodMedians> medians;
  for (std::size_t m = 0; m < kTableMethods.size(); ++m) medians.push_back(method_medians(all, m));
  const BenchTargets t = decide_targets(all, kTableMethods, medians, 12);
  ASSERT_EQ(t.ratios.size(), 4u);
  EXPECT_EQ(t.ratios[0].name, "experiments_to_5pct_vs_nelder-mead");
  EXPECT_EQ(t.ratios[0].uslc, 2.5);
  EXPECT_EQ(t.ratios[0].peer_value, 9.5);
  EXPECT_TRUE(t.ratios[0].met);  // 2.5 <= 9.5 / 3
  EXPECT_EQ(t.ratios[1].name, "experiments_to_5pct_vs_bobyqa");
  EXPECT_EQ(t.ratios[1].peer_value, std::nullopt);
  EXPECT_TRUE(t.ratios[1].met);  // BOBYQA never got there: 2.5 <= 12 / 2
  EXPECT_EQ(t.ratios[2].name, "robust_experiments_to_5pct_vs_nelder-mead");
  EXPECT_EQ(t.ratios[2].uslc, std::nullopt);
  EXPECT_FALSE(t.ratios[2].met);
  EXPECT_FALSE(t.ratios[3].met);
  ASSERT_EQ(t.limits.size(), 2u);
  EXPECT_EQ(t.limits[0].name, "reaches_nelder_mead_final_in_a_third");
  EXPECT_EQ(t.limits[0].limit, 4.0);
  EXPECT_FALSE(t.limits[0].met);
  ASSERT_EQ(t.shares.size(), 1u);  // amigo did not run
  EXPECT_EQ(t.shares[0].name, "final_cost_vs_simc");
  EXPECT_EQ(t.shares[0].plants_at_or_below, 2);
  EXPECT_TRUE(t.shares[0].met);
  ASSERT_TRUE(t.ms);
  EXPECT_EQ(t.ms->plants_ok, 1);
  EXPECT_EQ(t.ms->max_ms, 2.5);
  EXPECT_FALSE(t.ms->met);
  // Without uslc there is no target; without Nelder-Mead no target against it.
  const std::vector<LearningMethod> peers = {LearningMethod::nelder_mead, LearningMethod::bobyqa};
  std::vector<BenchPlant> without = plants;
  for (auto& p : without) p.outcomes = {p.outcomes[1], p.outcomes[2]};
  const std::vector<const BenchPlant*> w = {&without[0], &without[1]};
  const BenchTargets none = decide_targets(w, peers, {medians[1], medians[2]}, 12);
  EXPECT_TRUE(none.ratios.empty() && none.limits.empty() && none.shares.empty() && !none.ms);
}

TEST(TuningBenchmark, ARobustReferenceBelowTheUnconstrainedOneIsTheBestKnown) {
  BenchPlant p;
  p.has_model = true;
  p.reference.cost = 1.0, p.reference.robust_cost = 0.9;
  score_plant(p, {});
  EXPECT_EQ(p.best_known, 0.9);
  EXPECT_EQ(p.best_source, "model optimisation (Ms <= 2)");
  // Without a model there is no robust view.
  BenchPlant q;
  q.reference.cost = 1.0;
  q.outcomes = {outcome({2, 1.02}, {}, kNaN)};
  const std::vector<LearningMethod> uslc = {LearningMethod::uslc};
  score_plant(q, uslc);
  EXPECT_TRUE(std::isnan(q.robust_best_known));
  EXPECT_EQ(q.outcomes[0].to_5pct, 2);
  EXPECT_EQ(q.outcomes[0].robust_to_5pct, std::nullopt);
  EXPECT_EQ(method_medians({&q}, 0).robust.plants, 0);
}

TEST(TuningBenchmark, BadInputsAreRefused) {
  BenchPlant p = lags_n2();
  const Plant plant = make_plant(p.tuning_case);
  const TunerSettings t = reference_settings(p, 20);
  EXPECT_THROW(grid_starts(p, plant, t, make_controller(p.tuning_case).gains, 1),
               std::invalid_argument);
  EXPECT_THROW(optimise_reference(p, plant, 1, true), std::invalid_argument);
  TuningCase empty_window = p.tuning_case;
  empty_window.experiment.duration = empty_window.experiment.t0;
  EXPECT_THROW(bench_time_scale(empty_window), std::invalid_argument);
  // Outcomes that do not match the methods, medians that do not, no plant, no budget.
  EXPECT_THROW(score_plant(p, kTableMethods), std::invalid_argument);
  const auto plants = hand_made_table();
  const std::vector<const BenchPlant*> all = {&plants[0], &plants[1]};
  std::vector<MethodMedians> medians(kTableMethods.size());
  EXPECT_THROW(decide_targets(all, kTableMethods, {}, 12), std::invalid_argument);
  EXPECT_THROW(decide_targets(all, kTableMethods, medians, 0), std::invalid_argument);
  EXPECT_THROW(decide_targets({}, kTableMethods, medians, 12), std::invalid_argument);
  const std::vector<LearningMethod> two = {LearningMethod::uslc, LearningMethod::simc};
  EXPECT_THROW(decide_targets(all, two, {medians[0], medians[1]}, 12), std::invalid_argument);
}

TEST(MethodNames, OneTableBothWays) {
  for (const auto& [name, method] : kLearningMethodNames) {
    EXPECT_EQ(to_string(method), name);
    EXPECT_EQ(learning_method_named(name), method);
  }
  for (const auto& [name, refinement] : kRefinementNames) {
    EXPECT_EQ(to_string(refinement), name);
    EXPECT_EQ(refinement_named(name), refinement);
  }
  EXPECT_EQ(learning_method_named("simplex"), std::nullopt);
  EXPECT_EQ(refinement_named("newton"), std::nullopt);
  EXPECT_EQ(to_string(LearningMethod::ziegler_nichols), "ziegler-nichols");
  EXPECT_EQ(to_string(CaseRefinement::least_squares), "least-squares");
}

// Every method starts from the batch's initial gains: each must give a stable loop on its plant
// (scripts/ah-cases; the rule's Kp = 0.3/K, Ki = 2 Kp/T was not on ah-integrating and
// ah-resonant-w1, and every method's first experiment there diverged).
TEST(TuningBenchmark, EveryBatchCaseStartsStable) {
  int cases = 0;
  for (const auto& e :
       std::filesystem::directory_iterator(std::filesystem::path(USLC_SOURCE_DIR) / "cases/ah")) {
    if (e.path().extension() != ".toml") continue;
    const TuningCase c = load_case(e.path());
    ASSERT_TRUE(c.plant.transfer_function) << e.path();
    EXPECT_TRUE(
        loop_margins(parse_transfer_function(*c.plant.transfer_function), c.controller.gains)
            .stable)
        << c.name;
    ++cases;
  }
  EXPECT_EQ(cases, 31);
}

}  // namespace
}  // namespace uslc
