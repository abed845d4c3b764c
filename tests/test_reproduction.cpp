// The measures of docs/REPRODUCTION.md on hand-made tuning results whose answers are known.

#include <gtest/gtest.h>

#include <cmath>

#include "uslc/report/reproduction.hpp"

namespace uslc {
namespace {

//! A result whose best cost after experiment i is best_costs[i].
TuningResult result_with(std::vector<double> best_costs, bool converged = false) {
  TuningResult r{};  // zeroed indicators
  r.converged = converged;
  r.stop_reason = converged ? StopReason::threshold : StopReason::cycles;
  r.experiments = r.cycles = static_cast<int>(best_costs.size());
  r.initial_cost = best_costs.front();
  r.best_cost = best_costs.back();
  for (std::size_t i = 0; i < best_costs.size(); ++i) {
    CycleRecord c;
    c.cycle = static_cast<int>(i);
    c.cost = c.best_cost = best_costs[i];
    r.history.push_back(c);
  }
  return r;
}

TEST(Reproduction, ExperimentsToNelderMeadsCostCountFromOne) {
  const auto uslc = result_with({1.0, 0.5, 0.2, 0.1});
  auto nm = result_with(std::vector<double>(100, 0.3));
  const auto c = compare_with_nelder_mead("g", uslc, nm);
  ASSERT_TRUE(c.uslc_experiments_to_nm_cost);
  EXPECT_EQ(*c.uslc_experiments_to_nm_cost, 3);  // 0.2 <= 0.3 after the third experiment
  EXPECT_EQ(c.nm_experiments, 100);
  EXPECT_DOUBLE_EQ(*median_experiment_ratio({c}), 0.03);
  // Reaching the cost exactly counts.
  nm.best_cost = 0.5;
  EXPECT_EQ(*compare_with_nelder_mead("g", uslc, nm).uslc_experiments_to_nm_cost, 2);
}

TEST(Reproduction, NeverReachingNelderMeadsCostCountsAsInfinite) {
  const auto never = compare_with_nelder_mead("a", result_with({1.0, 0.9}), result_with({1.0, 0.1}));
  EXPECT_FALSE(never.uslc_experiments_to_nm_cost);
  const auto fast = compare_with_nelder_mead("b", result_with({0.1}), result_with({1.0, 0.5, 0.5, 0.5}));
  EXPECT_TRUE(std::isinf(*median_experiment_ratio({never, never, fast})));
  EXPECT_DOUBLE_EQ(*median_experiment_ratio({never, fast, fast}), 0.25);
  EXPECT_FALSE(median_experiment_ratio({}));
}

TEST(Reproduction, SeedSweepCountsConvergedRunsAndNamesFailedSeeds) {
  std::vector<TuningResult> runs;
  for (int i = 0; i < 5; ++i) {
    runs.push_back(result_with({1.0, 0.1 * (i + 1)}, i != 1 && i != 3));
    runs.back().best.standard.overshoot = 1.0 + i;  // 1..5 %
  }
  const SeedSweep s = summarize_seeds("g2a", runs);
  EXPECT_EQ(s.seeds, 5);
  EXPECT_EQ(s.converged, 3);
  EXPECT_EQ(s.failed, (std::vector<std::uint64_t>{2, 4}));  // seeds are 1-based
  EXPECT_DOUBLE_EQ(s.median_best_cost, 0.3);
  EXPECT_DOUBLE_EQ(s.median_overshoot, 3.0);
  EXPECT_DOUBLE_EQ(s.worst_overshoot, 5.0);
  EXPECT_EQ(s.overshoot_within_2pct, 2);
}

TEST(Reproduction, PaperReportsTheNumbersOfSection5) {
  const auto fig8 = paper_report("g1-10-1-1");
  ASSERT_TRUE(fig8);
  EXPECT_EQ(*fig8->overshoot, 0.3);
  EXPECT_EQ(*fig8->rise_time, 0.005);
  EXPECT_EQ(*fig8->settling_time, 1.2);
  EXPECT_EQ(*fig8->max_overshoot_during_learning, 11.0);
  EXPECT_EQ(*fig8->cycles, 9);
  EXPECT_EQ(*paper_report("g1-paper")->overshoot, 0.2);
  EXPECT_EQ(*paper_report("g2b")->overshoot, 2.0);
  EXPECT_FALSE(paper_report("g2a")->overshoot);  // the paper gives no G2A numbers
  EXPECT_FALSE(paper_report("no-such-case"));
}

TEST(Reproduction, TargetsAreMarkedFromTheMeasuredNumbers) {
  Reproduction r;
  r.command = "uslc reproduce";
  ReproducedCase g1;
  g1.name = "g1-paper";
  g1.report_dir = "reproduction/g1-paper";
  // J falls to 5 % of the initial within 20 cycles; overshoot 3 % misses the 2 % target.
  std::vector<double> costs(30, 0.05);
  costs[0] = 1.0;
  g1.result = result_with(costs);
  g1.result.best.standard.overshoot = 3.0;
  r.cases.push_back(g1);
  r.g1_tune_seconds = 0.25;
  r.g1_tune_cycles = 30;
  const std::string doc = reproduction_markdown(r);
  EXPECT_NE(doc.find("| G1 from (90, 3, 1): J <= 10 % of the initial within 20 cycles | 5 % (0.05 / 1); 5 % after 30 | met |"),
            std::string::npos)
      << doc;
  EXPECT_NE(doc.find("| G1: standard overshoot <= 2 % | 3 % | **missed** |"), std::string::npos) << doc;
  EXPECT_NE(doc.find("250 ms for 30 cycles"), std::string::npos);
  EXPECT_NE(doc.find("it stopped before 100 cycles"), std::string::npos);
  EXPECT_NE(doc.find("(reproduction/g1-paper/responses.svg)"), std::string::npos);
  EXPECT_NE(doc.find("not measured"), std::string::npos);  // no sweeps, no Nelder-Mead
}

}  // namespace
}  // namespace uslc
