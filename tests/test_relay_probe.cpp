// The relay-feedback start for open-loop unstable plants: the relay's law on an integrator
// (a triangle wave whose period and amplitude are known), the point the probe reads against the
// plant's true frequency response, the start it gives on the true plant, and its refusals.

#include <gtest/gtest.h>

#include <cmath>
#include <complex>
#include <numbers>
#include <stdexcept>
#include <string>

#include "uslc/analysis/loop_margins.hpp"
#include "uslc/analysis/relay_probe.hpp"
#include "uslc/control/relay.hpp"
#include "uslc/methods/case_runner.hpp"
#include "uslc/methods/plant_case.hpp"
#include "uslc/plant/plant.hpp"

namespace uslc {
namespace {

constexpr char kG2B[] = "(0.8*s^2+9.40*s+1.04)/(s^4+25.01*s^3+159.8*s^2+17.17*s-0.46)";

std::complex<double> response_at(const TransferFunction& g, double w) {
  const std::complex<double> s(0.0, w);
  std::complex<double> num = 0.0, den = 0.0;
  for (double c : g.num) num = num * s + c;  // descending powers
  for (double c : g.den) den = den * s + c;
  return num / den * std::exp(-s * g.delay);
}

RelayRunner simulated(const std::string& tf) {
  return [plant = Plant(parse_transfer_function(tf))](const ExperimentSettings& s) {
    return run_step_experiment(plant, PidSettings{}, s);
  };
}

static_assert(noexcept(std::declval<Relay&>().update(0.0, 0.0)), "per tick: noexcept");

// On 1/s the relay's output ramps y at +-d between the switching levels +-h: a triangle of
// amplitude h and period 4 h / d, to within the samples the switching waits for.
TEST(Relay, OnAnIntegratorGivesTheTriangleWave) {
  ExperimentSettings s;
  s.amplitude = 0.0;
  s.relay_amplitude = 2.0;
  s.relay_hysteresis = 0.1;
  s.duration = 2.0;
  s.sample_time = 1e-4;
  const StepResponse r = run_step_experiment(Plant(parse_transfer_function("1/s")), {}, s);
  ASSERT_FALSE(r.diverged);
  double lo = 0.0, hi = 0.0;
  int ups = 0;
  double first_up = 0.0, last_up = 0.0;
  for (std::size_t k = r.y.size() / 2; k < r.y.size(); ++k) {
    lo = std::min(lo, r.y[k]), hi = std::max(hi, r.y[k]);
    if (r.u[k] > r.u[k - 1]) (ups++ == 0 ? first_up : last_up) = r.t[k];
  }
  const double slack = 2.0 * s.sample_time * s.relay_amplitude;
  EXPECT_NEAR(hi, s.relay_hysteresis, slack);
  EXPECT_NEAR(lo, -s.relay_hysteresis, slack);
  ASSERT_GE(ups, 3);
  EXPECT_NEAR((last_up - first_up) / (ups - 1), 4.0 * 0.1 / 2.0, 4.0 * s.sample_time);
  for (double u : r.u) EXPECT_EQ(std::abs(u), 2.0);  // bounded input, switched on at once
}

TEST(Relay, SettingsAreChecked) {
  ExperimentSettings s;
  s.relay_amplitude = 1.0;
  s.open_loop = true;
  EXPECT_THROW(s.validate(), std::invalid_argument);
  s.open_loop = false;
  s.relay_hysteresis = -0.1;
  EXPECT_THROW(s.validate(), std::invalid_argument);
  s.relay_hysteresis = 0.0;
  s.relay_amplitude = NAN;
  EXPECT_THROW(s.validate(), std::invalid_argument);
  RelayProbeOptions o;
  o.amplitude = 0.0;
  EXPECT_THROW(probe_relay(simulated("1/(s-1)"), o), std::invalid_argument);
}

// The point read is the plant's own G(jw) (first harmonics, the hold divided out): within
// 1 % in magnitude and 1 deg in phase, and within the 15 deg the probe seeks of -120 deg, on
// G2B (relative degree 2: its phase rises from -180 deg with h) and on 1/(s-1) (relative degree
// 1: it falls from -90 deg) and a delayed unstable lag.
TEST(RelayProbe, ReadsThePlantsFrequencyResponse) {
  for (const std::string& tf :
       {std::string(kG2B), std::string("1/(s-1)"), std::string("exp(-0.1*s)/(s-1)")}) {
    const RelayProbe p = probe_relay(simulated(tf), {});
    const std::complex<double> truth = response_at(parse_transfer_function(tf), p.frequency);
    EXPECT_NEAR(std::abs(p.point) / std::abs(truth), 1.0, 0.01) << tf;
    EXPECT_NEAR(std::arg(p.point / truth) * 180.0 / std::numbers::pi, 0.0, 1.0) << tf;
    EXPECT_NEAR(std::arg(p.point) * 180.0 / std::numbers::pi, -120.0, 15.0) << tf;
    EXPECT_LE(p.experiments, 12) << tf;
    EXPECT_GT(p.hysteresis, 0.0) << tf;
  }
}

// Under white measurement noise up to a third of G2B's oscillation at the target (std 1e-4 to
// 3e-3 against an amplitude near 0.01), the hysteresis stays above 3 noise stds, so the plant
// and not the noise switches the relay, and the point is read within 2 % and 1 deg. (Below
// that floor the relay chatters on the noise: a 1e-4 noise once gave a "point" 47 x too large.)
TEST(RelayProbe, ReadsThroughMeasurementNoise) {
  const Plant plant(parse_transfer_function(kG2B));
  for (const double noise : {1e-4, 1e-3, 3e-3}) {
    const RelayRunner run = [&](const ExperimentSettings& settings) {
      ExperimentSettings s = settings;
      s.noise_std = noise;
      s.noise_seed = 5;
      return run_step_experiment(plant, PidSettings{}, s);
    };
    const RelayProbe p = probe_relay(run, {});
    const std::complex<double> truth = response_at(parse_transfer_function(kG2B), p.frequency);
    EXPECT_NEAR(std::abs(p.point) / std::abs(truth), 1.0, 0.02) << noise;
    EXPECT_NEAR(std::arg(p.point / truth) * 180.0 / std::numbers::pi, 0.0, 1.0) << noise;
    EXPECT_NEAR(std::arg(p.point) * 180.0 / std::numbers::pi, -120.0, 15.0) << noise;
    EXPECT_GE(p.hysteresis, 3.0 * noise) << noise;
  }
}

// Where the plant's phase peaks short of -120 deg ((s+1)/(s^2 (s+5)) reaches -138 deg at
// most), the probe takes the test nearest it.
TEST(RelayProbe, TakesTheNearestPointWhereThePhasePeaksShortOfTheTarget) {
  const std::string tf = "(s+1)/(s^2*(s+5))";
  const RelayProbe p = probe_relay(simulated(tf), {});
  const double phase = std::arg(p.point) * 180.0 / std::numbers::pi;
  EXPECT_LT(phase, -137.0);
  EXPECT_GT(phase, -150.0);
  const std::complex<double> truth = response_at(parse_transfer_function(tf), p.frequency);
  EXPECT_NEAR(std::abs(p.point) / std::abs(truth), 1.0, 0.01);
}

// A relay cannot hold a plant of the wrong sign (lost at once), nor one that needs phase lead
// to be held (1/(s^2 - 0.01): -180 deg at every frequency; its chatter holds, every test with a
// hysteresis is lost); and a plant whose phase peaks far short of the target (1/((s-1)(s+2)):
// -160 deg) gives no point a start can be made from: refused, saying why.
TEST(RelayProbe, RefusesWhatTheRelayCannotHold) {
  for (const auto& [tf, why] : {std::pair{"-1/(s-1)", "cannot hold the plant"},
                                std::pair{"1/(s^2-0.01)", "no steady oscillation"},
                                std::pair{"1/((s-1)*(s+2))", "nor within twice that"}}) {
    try {
      probe_relay(simulated(tf), {});
      ADD_FAILURE() << tf << " accepted";
    } catch (const std::runtime_error& e) {
      EXPECT_NE(std::string(e.what()).find(why), std::string::npos) << tf << ": " << e.what();
    }
  }
}

// The derived case of an open-loop unstable plant: the relay's start stabilises the true plant
// with Ms within the tuner's start limit of 2 (2.6 on the delayed lag, whose stable range one
// point cannot see: Ms 2.50), and its window is 15 half-periods.
TEST(RelayProbe, TheDerivedStartStabilisesTheTruePlant) {
  for (const auto& [tf, ms] :
       {std::pair{std::string(kG2B), 2.0}, std::pair{std::string("1/(s-1)"), 2.0},
        std::pair{std::string("exp(-0.1*s)/(s-1)"), 2.6},
        std::pair{std::string("(s+1)/(s^2*(s+5))"), 2.0}}) {
    const TransferFunction plant = parse_transfer_function(tf);
    const OpenLoopProbe probe = probe_transfer_function(plant);
    ASSERT_TRUE(probe.relay) << tf;
    EXPECT_GT(probe.experiments, probe.relay->experiments) << tf;  // the steps that showed it
    const TuningCase c = case_for_plant(tf, probe, TuningSpec::balanced);
    const LoopMargins m = loop_margins(plant, c.controller.gains);
    EXPECT_TRUE(m.stable) << tf;
    EXPECT_LE(m.ms, ms) << tf;
    EXPECT_DOUBLE_EQ(c.experiment.duration, 15.0 * probe.relay->half_period()) << tf;
    EXPECT_DOUBLE_EQ(c.target.values.rise_time, 1.5 * probe.relay->half_period()) << tf;
  }
}

// Output bounds stop G2B's open-loop steps (the 4th, at 27.6 s, |y| = 2) while its slope still
// grows beyond a ramp's: taken for unstable, the relay tests follow, as without the bounds. An
// integrator's ramp into the same bound, or a lag's concave rise, is refused as a step too
// large for the bounds.
TEST(RelayProbe, AStepThatGrowsEverFasterIntoABoundLeadsToTheRelay) {
  SafetyLimits bounds;
  bounds.y_min = -2.0, bounds.y_max = 2.0;
  const OpenLoopProbe p = probe_transfer_function(parse_transfer_function(kG2B), 1.0, bounds);
  ASSERT_TRUE(p.relay);
  EXPECT_EQ(p.experiments - p.relay->experiments, 4);
  EXPECT_NEAR(std::arg(p.relay->point) * 180.0 / std::numbers::pi, -120.0, 15.0);
  for (const std::string tf : {"1/s", "2/(s+1)^4"}) {
    SafetyLimits low;
    low.y_max = 0.35;
    try {
      probe_transfer_function(parse_transfer_function(tf), 0.3, low);
      ADD_FAILURE() << tf << " accepted";
    } catch (const std::runtime_error& e) {
      EXPECT_NE(std::string(e.what()).find("crossed an output bound"), std::string::npos)
          << e.what();
    }
  }
}

// 1/(s-1) tuned from its relay start: every fit of the identification is stable, so the fit
// calls the learned loop unstable; the plant held that loop on the learning window, which
// refutes the fit there (SafetyFilter::refuted_at), so the learned loop is verified on the
// plant and is stable there within the spec.
TEST(RelayProbe, AnUnstablePlantsLearnedLoopIsVerifiedWhereThePlantRefutesTheFit) {
  const std::string tf = "1/(s-1)";
  const TransferFunction plant = parse_transfer_function(tf);
  const TuningCase c = case_for_plant(tf, probe_transfer_function(plant), TuningSpec::balanced);
  const CaseRun run = run_case(c);
  ASSERT_TRUE(run.result.verification.verified) << run.result.verification.reason;
  const LoopMargins m = loop_margins(plant, run.result.best_gains);
  EXPECT_TRUE(m.stable);
  EXPECT_LE(m.ms, 1.6);
  EXPECT_LE(run.result.verification.evaluation.standard.overshoot, 5.0);
}

}  // namespace
}  // namespace uslc
