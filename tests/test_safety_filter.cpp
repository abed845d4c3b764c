// The safety filter (docs/TUNING.md, "The safety filter"): the model set of the identification
// and the filter's verdicts on candidates whose true behaviour the plant's model tells.

#include <gtest/gtest.h>

#include <filesystem>

#include "uslc/analysis/identification.hpp"
#include "uslc/analysis/loop_margins.hpp"
#include "uslc/methods/case_runner.hpp"
#include "uslc/tuning/case_file.hpp"
#include "uslc/tuning/safety_filter.hpp"
#include "uslc/tuning/tuner.hpp"

namespace uslc {
namespace {

// A second-order plant with a delay: PID loops on it go unstable within a decade of gain.
const TransferFunction kPlant = parse_transfer_function("exp(-0.5*s)/(2*s+1)^2");

struct Rig {
  PidSettings pid;
  ExperimentSettings experiment;
  TunerSettings tuner;
  Rig() {
    pid.gains = {0.5, 0.2, 0.2, 10.0};
    experiment.duration = 30.0;
    experiment.sample_time = 0.02;
  }
  StepResponse run(const PidGains& g) const {
    PidSettings p = pid;
    p.gains = g;
    return run_step_experiment(Plant(kPlant), p, experiment);
  }
};

// Three safe experiments around the initial gains: enough for a trusted fit.
const PidGains kSeen[3] = {{0.5, 0.2, 0.2, 10.0}, {0.6, 0.22, 0.25, 10.0}, {0.45, 0.18, 0.3, 10.0}};

SafetyLimits limits() {
  SafetyLimits l;
  l.max_overshoot = 0.3;
  l.max_abs_u = 20.0;
  l.resolved = true;
  return l;
}

TEST(ModelSet, HoldsTheFitFirstAndTwoEndsPerParameter) {
  const Rig rig;
  std::vector<StepResponse> responses;
  for (const PidGains& g : kSeen) responses.push_back(rig.run(g));
  std::vector<const StepResponse*> data;
  for (const StepResponse& r : responses) data.push_back(&r);
  IdentificationOptions o;
  o.time_scale = 2.0;
  const std::optional<IdentifiedModel> fit = identify_model(data, o);
  ASSERT_TRUE(fit);
  const std::optional<ModelSet> set = model_set(data, *fit, o, 0.95);
  ASSERT_TRUE(set);
  ASSERT_TRUE(set->determined);
  const std::size_t params = fit->integrating ? 5 : 6;
  EXPECT_EQ(set->models.size(), 2 * params + 1);
  EXPECT_EQ(set->models.front().to_string(), fit->model.to_string());
  EXPECT_NEAR(set->radius, fit->integrating ? 3.3272 : 3.5485, 1e-3);  // sqrt(chi2_p(0.95))
  EXPECT_GE(set->autocorrelation_time, 1.0);
  // Every member was pulled into the likelihood region: all describe the same plant, within a
  // fraction of the DC gain (the data pin it down).
  for (const TransferFunction& m : set->models) {
    EXPECT_NEAR(m.dc_gain(), fit->model.dc_gain(), 0.2 * std::abs(fit->model.dc_gain())) << m.to_string();
  }
  const std::optional<ModelSet> again = model_set(data, *fit, o, 0.95);
  ASSERT_TRUE(again);
  for (std::size_t i = 0; i < set->models.size(); ++i)
    EXPECT_EQ(set->models[i].to_string(), again->models[i].to_string());  // deterministic
  EXPECT_THROW(model_set(data, *fit, o, 1.0), std::invalid_argument);
  EXPECT_THROW(model_set(data, *fit, o, 0.0), std::invalid_argument);
}

SafetyFilter trusted_filter(const Rig& rig) {
  SafetyFilter f(rig.tuner, rig.pid, rig.experiment);
  for (const PidGains& g : kSeen) f.observe(rig.run(g), g, true, limits());
  return f;
}

TEST(SafetyFilter, RefusesWhatThePlantShowsUnsafeAndPassesWhatItShowsSafe) {
  const Rig rig;
  SafetyFilter f = trusted_filter(rig);
  // A gain far past the stability limit: unstable on the plant itself.
  const PidGains unstable{12.0, 3.0, 0.2, 10.0};
  ASSERT_FALSE(closed_loop_stable(kPlant, unstable));
  const FilterVerdict refused = f.check(kSeen[0], unstable, rig.experiment);
  EXPECT_FALSE(refused.passed);
  EXPECT_TRUE(f.trusted());
  EXPECT_FALSE(refused.text().empty());
  // A small step from safe gains, on a loop the plant runs well within the bounds.
  const PidGains near{0.55, 0.21, 0.22, 10.0};
  const StepResponse truth = rig.run(near);
  ASSERT_LT(response_bounds(truth, 3).overshoot, 0.1);
  EXPECT_TRUE(f.check(kSeen[0], near, rig.experiment).passed) << f.check(kSeen[0], near, rig.experiment).text();
  EXPECT_GT(f.predictions(), 0);
}

TEST(SafetyFilter, MovesAnUnsafeCandidateBackToGainsThePlantRunsSafely) {
  const Rig rig;
  SafetyFilter f = trusted_filter(rig);
  const PidGains bold{4.0, 1.5, 0.2, 10.0};
  const SafetyFilter::Outcome out = f.filter(kSeen[0], bold, rig.experiment);
  EXPECT_FALSE(out.verdict.passed);
  ASSERT_TRUE(out.gains);
  EXPECT_FALSE(out.adjustment.empty());
  // Whatever it moved to, the plant runs it within every bound.
  const StepResponse truth = rig.run(*out.gains);
  const ResponseBounds b = response_bounds(truth, 3);
  EXPECT_FALSE(b.diverged);
  EXPECT_TRUE(closed_loop_stable(kPlant, *out.gains));
  EXPECT_LE(b.overshoot, limits().max_overshoot);
  EXPECT_LE(b.peak_abs_u, limits().max_abs_u);
}

TEST(SafetyFilter, UntrustedItKeepsCandidatesWithinTheTrustRadius) {
  const Rig rig;
  SafetyFilter f(rig.tuner, rig.pid, rig.experiment);
  f.observe(rig.run(kSeen[0]), kSeen[0], true, limits());  // one response: not trusted
  const PidGains far{kSeen[0].kp * 3.0, kSeen[0].ki, kSeen[0].kd, 10.0};  // ln 3 = 1.1 > 0.7
  const FilterVerdict v = f.check(kSeen[0], far, rig.experiment);
  EXPECT_FALSE(f.trusted());
  EXPECT_FALSE(v.passed);
  EXPECT_EQ(v.constraint, "trust radius");
  EXPECT_NEAR(v.predicted, std::log(3.0), 1e-12);
  EXPECT_DOUBLE_EQ(f.trust_radius(), rig.tuner.filter.trust_radius);
  // It grows with each safe experiment seen.
  f.observe(rig.run(kSeen[1]), kSeen[1], true, limits());
  EXPECT_DOUBLE_EQ(f.trust_radius(), rig.tuner.filter.trust_radius * (1.0 + rig.tuner.filter.trust_growth));
  f.observe(rig.run(kSeen[2]), kSeen[2], false, limits());  // an unsafe one does not count
  EXPECT_DOUBLE_EQ(f.trust_radius(), rig.tuner.filter.trust_radius * (1.0 + rig.tuner.filter.trust_growth));
}

TEST(SafetyFilter, SettingsAreChecked) {
  SafetyFilterSettings s;
  s.validate();
  for (auto bad : {+[](SafetyFilterSettings& x) { x.confidence = 1.0; },
                   +[](SafetyFilterSettings& x) { x.margin = -0.1; },
                   +[](SafetyFilterSettings& x) { x.min_responses = 0; },
                   +[](SafetyFilterSettings& x) { x.trust_radius = 0.0; },
                   +[](SafetyFilterSettings& x) { x.refusals = 0; }}) {
    SafetyFilterSettings x;
    bad(x);
    EXPECT_THROW(x.validate(), std::invalid_argument);
  }
}

TEST(SafetyFilter, CaseKeys) {
  const std::string base =
      "[plant]\ntransfer_function = \"1/(s+1)\"\n[controller]\nkp = 1\nki = 1\nkd = 0\n"
      "[experiment]\nduration = 5\nsample_time = 0.01\n[safety]\n";
  const TuningCase c = parse_case(base + "filter = false\nfilter_confidence = 0.9\nfilter_margin = 0.2\n", "t");
  EXPECT_FALSE(c.filter.enabled);
  EXPECT_DOUBLE_EQ(c.filter.confidence, 0.9);
  EXPECT_DOUBLE_EQ(c.filter.margin, 0.2);
  EXPECT_TRUE(parse_case(base, "t").filter.enabled);
  for (const char* bad : {"filter_confidence = 1.0\n", "filter_margin = -0.1\n", "filter = 3\n"}) {
    try {
      parse_case(base + bad, "t");
      ADD_FAILURE() << bad;
    } catch (const std::invalid_argument& e) {
      EXPECT_NE(std::string(e.what()).find(std::string(bad).substr(0, std::string(bad).find(' '))),
                std::string::npos)
          << e.what();
    }
  }
}

// On the batch's case where the unfiltered tuner broke most constraints (4 of 13 experiments
// unsafe, docs/TUNING.md), the filter keeps every experiment safe at a J no worse than 5 %.
TEST(SafetyFilter, TheTunerRunsNoUnsafeExperimentOnSopdt) {
  const TuningCase tc =
      load_case(std::filesystem::path(USLC_SOURCE_DIR) / "cases/ah/ah-sopdt-t0.1.toml");
  RunCaseOptions o;
  o.policy_path = std::filesystem::path(USLC_SOURCE_DIR) / "models/uslc-policy.json";
  TuningResult r[2];
  for (const bool on : {false, true}) {
    o.adjust_tuner = [on](TunerSettings& t) { t.filter.enabled = on; };
    r[on] = run_case(tc, o).result;
  }
  EXPECT_GT(r[0].unsafe_experiments, 0);
  EXPECT_EQ(r[1].unsafe_experiments, 0);
  EXPECT_GT(r[1].filtered_candidates, 0);
  EXPECT_LE(r[1].best_cost, 1.05 * r[0].best_cost);
}

}  // namespace
}  // namespace uslc
