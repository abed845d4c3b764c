// The measurement of uslc bench tuning --noise (methods/noise_benchmark.hpp): the sensor effects
// in each case's own terms, the clean-plant score against the tuner's own first experiment, and
// the ratios and summaries of hand-made outcomes with answers worked out by hand.

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <limits>
#include <stdexcept>
#include <vector>

#include "uslc/methods/noise_benchmark.hpp"

namespace uslc {
namespace {

TuningCase batch_case(const char* name) {
  return load_case(std::filesystem::path(USLC_SOURCE_DIR) / "cases/ah" / name);
}

TEST(NoiseBenchmark, SensorEffectsAreFractionsOfTheStepAndTheWindow) {
  TuningCase c = batch_case("ah-lags-n2.toml");
  c.experiment.amplitude = -2.0;
  c.experiment.t0 = 1.0;
  c.experiment.duration = 41.0;  // a 40 s window
  const TuningCase n = with_sensor_effects(c, {0.01, 0.05, 0.2, 0.001}, 7);
  EXPECT_DOUBLE_EQ(n.experiment.noise_std, 0.02);
  EXPECT_EQ(n.experiment.noise_seed, 7u);
  EXPECT_DOUBLE_EQ(n.experiment.noise_time, 2.0);
  EXPECT_DOUBLE_EQ(n.experiment.drift, 0.2 * 2.0 / 40.0);  // 0.4 over the window
  EXPECT_DOUBLE_EQ(n.experiment.quantum, 0.002);
  // All zero: the case's own sensor effects go too (a clean run is clean).
  c.experiment.noise_std = 0.5;
  c.experiment.quantum = 0.1;
  const TuningCase clean = with_sensor_effects(c, {}, 0);
  EXPECT_EQ(clean.experiment.noise_std, 0.0);
  EXPECT_EQ(clean.experiment.quantum, 0.0);
  EXPECT_FALSE(SensorEffects{}.any());
  EXPECT_TRUE((SensorEffects{0.0, 0.0, 0.0, 0.01}.any()));
  EXPECT_FALSE((SensorEffects{0.0, 0.0, 0.0, 0.01}.random()));
}

// The clean-plant score is the case's J as the tuner measures its first experiment, whatever
// sensor the case itself has.
TEST(NoiseBenchmark, CleanPlantCostIsTheTunersFirstExperimentOnTheCleanPlant) {
  for (const char* name : {"ah-lags-n2.toml", "ah-fopdt-t5.toml", "ah-nmp-a0.5.toml"}) {
    TuningCase c = batch_case(name);
    c.learning.cycles = 1;
    const CaseRun run = run_case(c);
    const double window = c.experiment.duration - c.experiment.t0;
    EXPECT_NEAR(clean_plant_cost(c, run.result.initial_gains, window), run.result.initial_cost,
                1e-9 * run.result.initial_cost)
        << name;
    TuningCase noisy = with_sensor_effects(c, {0.03, 0.0, 0.0, 0.0}, 1);
    EXPECT_EQ(clean_plant_cost(noisy, run.result.initial_gains, window),
              clean_plant_cost(c, run.result.initial_gains, window))
        << name;
  }
}

// 1/(s+1)^2 under PI: s^3 + 2 s^2 + (1 + Kp) s + Ki is unstable for Ki > 2 (1 + Kp).
TEST(NoiseBenchmark, AnUnstableLoopCostsInfinity) {
  const TuningCase c = batch_case("ah-lags-n2.toml");
  EXPECT_EQ(clean_plant_cost(c, {50.0, 500.0, 0.0, 100.0}, c.experiment.duration - c.experiment.t0),
            std::numeric_limits<double>::infinity());
}

TEST(NoiseBenchmark, RatiosAreAgainstTheCleanRunOnItsOwnWindow) {
  const TuningCase c = batch_case("ah-lags-n2.toml");
  TuningResult clean;
  clean.best_gains = make_controller(c).gains;
  clean.experiments = 4;
  clean.window = 2.0 * (c.experiment.duration - c.experiment.t0);
  TuningResult same = clean, other = clean;
  same.experiments = 9;
  other.best_gains.kp *= 1.5;
  other.experiments = 12;
  const NoiseOutcome n = score_noise_runs(c, clean, {same, other, same}, {1, 2, 3});
  EXPECT_EQ(n.window, clean.window);
  EXPECT_DOUBLE_EQ(n.clean_cost, clean_plant_cost(c, clean.best_gains, clean.window));
  ASSERT_EQ(n.runs.size(), 3u);
  EXPECT_EQ(n.runs[0].ratio, 1.0);
  EXPECT_EQ(n.runs[1].noise_seed, 2u);
  EXPECT_DOUBLE_EQ(n.runs[1].ratio,
                   clean_plant_cost(c, other.best_gains, clean.window) / n.clean_cost);
  EXPECT_EQ(n.median_ratio(), 1.0);  // of {1, r, 1}
  EXPECT_EQ(n.worst_ratio(), std::max(1.0, n.runs[1].ratio));
  EXPECT_EQ(n.median_experiments(), 9.0);
  EXPECT_THROW(score_noise_runs(c, clean, {same}, {1, 2}), std::invalid_argument);
}

NoiseOutcome outcome(std::vector<double> ratios, std::vector<int> experiments) {
  NoiseOutcome n;
  for (std::size_t i = 0; i < ratios.size(); ++i) {
    NoisyRun r;
    r.ratio = ratios[i];
    r.experiments = experiments[i];
    n.runs.push_back(r);
  }
  return n;
}

TEST(NoiseBenchmark, SummaryTakesEachCasesMedianOverSeeds) {
  const NoiseOutcome a = outcome({1.0, 2.0, 9.0}, {10, 20, 30});  // median 2, 20 experiments
  const NoiseOutcome b = outcome({8.0, 8.0}, {5, 7});             // median 8, 6
  const NoiseOutcome c = outcome({0.5}, {40});                    // median 0.5, 40
  const NoiseSummary s = summarise_noise({&a, &b, &c});
  EXPECT_EQ(s.cases, 3u);
  EXPECT_DOUBLE_EQ(s.median_ratio, 2.0);
  EXPECT_NEAR(s.geometric_mean_ratio, std::cbrt(2.0 * 8.0 * 0.5), 1e-12);  // 2
  EXPECT_EQ(s.worst_ratio, 8.0);  // b's median, not a's single 9
  EXPECT_EQ(s.worst_case, 1u);
  EXPECT_DOUBLE_EQ(s.median_experiments, 20.0);
  EXPECT_THROW(summarise_noise({}), std::invalid_argument);
}

}  // namespace
}  // namespace uslc
