// The case of `uslc tune --plant`: the open-loop probe's gain and time scale on plants whose
// values are known (a delayed lag, the batch's integrating plant, a fast lag), its refusals
// (open-loop unstable, a plant that never moves), the derived case against the batch's own
// case file, and the TOML it prints read back.

#include <gtest/gtest.h>

#include <filesystem>
#include <stdexcept>
#include <string>

#include "uslc/analysis/loop_margins.hpp"
#include "uslc/analysis/open_loop_probe.hpp"
#include "uslc/methods/plant_case.hpp"
#include "uslc/plant/plant.hpp"

namespace uslc {
namespace {

OpenLoopRunner simulated(const std::string& tf) {
  return [plant = Plant(parse_transfer_function(tf))](const ExperimentSettings& s) {
    return run_step_experiment(plant, PidSettings{}, s);
  };
}

// exp(-s)/(1+5s): K = 1 and T = L + T1 = 6 s. Windows 1, 4, 16 s are too short; 64 s settles.
TEST(OpenLoopProbe, DelayedLagGivesItsGainAndResidenceTime) {
  const OpenLoopProbe p = probe_open_loop(simulated("exp(-s)/(1+5*s)"), {});
  EXPECT_FALSE(p.integrating);
  EXPECT_NEAR(p.gain, 1.0, 1e-3);
  EXPECT_NEAR(p.time_scale, 6.0, 0.01 * 6.0);
  EXPECT_EQ(p.experiments, 4);
  EXPECT_EQ(p.window, 64.0);
}

// The batch's integrating plant (s+6)^2/(s (s+1)^2 (s+36)): Kv = 1, the ramp's lag
// 2 + 1/36 - 2/6, so T = 2.694 s as scripts/ah-cases writes it.
TEST(OpenLoopProbe, IntegratingPlantGivesItsVelocityGainAndLag) {
  const OpenLoopProbe p = probe_open_loop(simulated("(s+6)^2/(s*(s+1)^2*(s+36))"), {});
  EXPECT_TRUE(p.integrating);
  EXPECT_NEAR(p.gain, 1.0, 1e-3);
  EXPECT_NEAR(p.time_scale, 2.0 + 1.0 / 36.0 - 2.0 / 6.0 + 1.0, 0.02 * 2.694);
}

// A fast lag settles in the first window's first samples: once more on 15 T resolves it.
TEST(OpenLoopProbe, FastPlantIsResolvedOnAShorterWindow) {
  const OpenLoopProbe p = probe_open_loop(simulated("2/(0.001*s+1)"), {});
  EXPECT_NEAR(p.gain, 2.0, 1e-3);
  EXPECT_NEAR(p.time_scale, 0.001, 0.01 * 0.001);
  EXPECT_EQ(p.experiments, 2);
  EXPECT_LT(p.window, 0.02);  // 15 T of the first window's coarse estimate
}

TEST(OpenLoopProbe, RefusesWhatItCannotProbe) {
  const auto message = [](const std::string& tf) {
    try {
      probe_open_loop(simulated(tf), {});
    } catch (const std::runtime_error& e) {
      return std::string(e.what());
    }
    return std::string("accepted");
  };
  EXPECT_NE(message("1/(s-1)").find("open-loop unstable"), std::string::npos);
  EXPECT_NE(message("1/(s^2-0.01)").find("open-loop unstable"), std::string::npos);
  // G2B's nominal plant: a slow unstable pole (+0.027 rad/s) whose step ramps on a 4 s window.
  EXPECT_NE(message("(0.8*s^2+9.40*s+1.04)/(s^4+25.01*s^3+159.8*s^2+17.17*s-0.46)")
                .find("open-loop unstable"),
            std::string::npos);
  EXPECT_NE(message("exp(-50000*s)/(s+1)").find("never moved"), std::string::npos);
  OpenLoopProbeOptions bad;
  bad.amplitude = 0.0;
  EXPECT_THROW(probe_open_loop(simulated("1/(s+1)"), bad), std::invalid_argument);
}

// The derived case of ah-fopdt-t5 is the batch's case file, but for the spec's overshoot.
TEST(PlantCase, DerivedCaseIsTheBatchRule) {
  const std::string tf = "exp(-s)/(1+5*s)";
  const TuningCase derived =
      case_for_plant(tf, probe_open_loop(simulated(tf), {}), TuningSpec::robust);
  const TuningCase batch =
      load_case(std::filesystem::path(USLC_SOURCE_DIR) / "cases/ah/ah-fopdt-t5.toml");
  const auto near = [](double a, double b) { return std::abs(a - b) <= 0.01 * std::abs(b); };
  EXPECT_TRUE(near(derived.controller.gains.kp, batch.controller.gains.kp));
  EXPECT_TRUE(near(derived.controller.gains.ki, batch.controller.gains.ki));
  EXPECT_TRUE(near(derived.controller.gains.kd, batch.controller.gains.kd));
  EXPECT_TRUE(near(derived.controller.gains.n, batch.controller.gains.n));
  EXPECT_TRUE(near(derived.experiment.duration, batch.experiment.duration));
  EXPECT_TRUE(near(derived.experiment.sample_time, batch.experiment.sample_time));
  EXPECT_TRUE(near(derived.target.values.rise_time, batch.target.values.rise_time));
  EXPECT_TRUE(near(derived.target.values.settling_time, batch.target.values.settling_time));
  EXPECT_EQ(derived.target.values.overshoot, spec_limits(TuningSpec::robust).max_overshoot);
  EXPECT_EQ(derived.learning.max_sensitivity, 1.4);
  EXPECT_EQ(derived.target.scale, CostScale::relative);
}

// A lightly damped plant's window covers its open-loop ringing: G1 = 8/(s^2 + 0.878 s + 21.5)
// has T = 0.042 s, but its poles -0.439 +- 4.62j decay as exp(-0.439 t), so the 2 % band holds
// from about ln(50 * 1.004) / 0.439 = 8.9 s (the envelope's; the response itself settles a
// little before it). 15 T (0.62 s) would hide what a loop leaves of that mode.
TEST(PlantCase, ALightlyDampedPlantsWindowCoversItsRinging) {
  const std::string tf = "8/(s^2+0.878*s+21.5)";
  const OpenLoopProbe probe = probe_open_loop(simulated(tf), {});
  const TuningCase derived = case_for_plant(tf, probe, TuningSpec::balanced);
  EXPECT_LT(15.0 * probe.time_scale, 1.0);
  EXPECT_GT(derived.experiment.duration, 7.5);
  EXPECT_LT(derived.experiment.duration, std::log(50.0 * 1.0045) / 0.439 + 0.1);
  // The samples still resolve the targets: the sample time is the rule's, 15 T / 1500.
  EXPECT_NEAR(derived.experiment.sample_time, 15.0 * probe.time_scale / 1500.0, 1e-15);
}

// The initial gains of an integrating plant's case keep its loop stable, with a phase margin
// of at least 45 deg (the batch's rule, Kp = 0.3/K and Ki = 2 Kp/T, is unstable on its own
// ah-integrating: phase margin -7 deg).
TEST(PlantCase, IntegratingPlantsStartStable) {
  for (const std::string tf : {"(s+6)^2/(s*(s+1)^2*(s+36))", "1/(s*(1+s))", "exp(-s)/s",
                               "exp(-5*s)/s", "1/(s*(1+10*s))", "3/(s*(1+0.2*s))"}) {
    const TransferFunction plant = parse_transfer_function(tf);
    const OpenLoopProbe probe = probe_open_loop(simulated(tf), {});
    ASSERT_TRUE(probe.integrating) << tf;
    const TuningCase c = case_for_plant(tf, probe, TuningSpec::balanced);
    const LoopMargins m = loop_margins(plant, c.controller.gains);
    EXPECT_TRUE(m.stable) << tf;
    EXPECT_GE(m.phase_margin, 45.0) << tf;
  }
}

// Lightly damped plants: the rule's Ki = 2 Kp/T (T their short residence time) makes their
// loops unstable (ah-resonant-w1: gain margin 0.47; G1), so the start is made safe on a model
// fitted to the probe's step: the true loop is stable with Ms within 2.2 (the model's limit
// 2, plus what the fit misses). A plant the rule already suits keeps the rule's gains
// (DerivedCaseIsTheBatchRule).
TEST(PlantCase, LightlyDampedPlantsStartStable) {
  for (const std::string tf : {"1/((s+1)*(s^2+0.2*s+1))", "8/(s^2+0.878*s+21.5)", "1/(s^2+0.1*s+1)",
                               "exp(-0.2*s)/((s+1)*(s^2+0.4*s+4))"}) {
    const TransferFunction plant = parse_transfer_function(tf);
    const OpenLoopProbe probe = probe_open_loop(simulated(tf), {});
    const TuningCase c = case_for_plant(tf, probe, TuningSpec::balanced);
    const LoopMargins m = loop_margins(plant, c.controller.gains);
    EXPECT_TRUE(m.stable) << tf;
    EXPECT_LE(m.ms, 2.2) << tf;
  }
}

TEST(PlantCase, PrintedCaseReadsBackTheSame) {
  OpenLoopProbe probe;
  probe.gain = 2.5;
  probe.time_scale = 0.37;
  TuningCase c = case_for_plant("exp(-0.1*s)/(0.27*s+1)", probe, TuningSpec::fast, -2.0);
  c.name = "quote \" backslash \\ newline \n tab \t end";
  const TuningCase back = parse_case(case_toml(c), "printed");
  EXPECT_EQ(back.name, c.name);
  EXPECT_EQ(back.description, c.description);
  EXPECT_EQ(*back.plant.transfer_function, *c.plant.transfer_function);
  EXPECT_EQ(back.controller.gains.kp, c.controller.gains.kp);
  EXPECT_EQ(back.controller.gains.ki, c.controller.gains.ki);
  EXPECT_EQ(back.controller.gains.kd, c.controller.gains.kd);
  EXPECT_EQ(back.controller.gains.n, c.controller.gains.n);
  EXPECT_EQ(back.experiment.amplitude, -2.0);
  EXPECT_EQ(back.experiment.duration, c.experiment.duration);
  EXPECT_EQ(back.experiment.sample_time, c.experiment.sample_time);
  EXPECT_EQ(back.target.values.overshoot, 0.10);
  EXPECT_EQ(back.target.values.rise_time, c.target.values.rise_time);
  EXPECT_EQ(back.learning.max_sensitivity, 2.0);
  EXPECT_EQ(back.target.scale, CostScale::relative);
}

// The keys --plant's flags set read back too; left unset, they are not written at all.
TEST(PlantCase, PrintedCaseKeepsTheControllerFlags) {
  OpenLoopProbe probe;
  probe.gain = 1.0;
  probe.time_scale = 2.0;
  TuningCase c = case_for_plant("1/(2*s+1)", probe, TuningSpec::balanced);
  EXPECT_EQ(case_toml(c).find("u_min"), std::string::npos);
  EXPECT_EQ(case_toml(c).find("mode"), std::string::npos);
  c.controller.mode = ControllerMode::discrete;
  c.controller.u_min = -0.25;
  c.controller.u_max = 3.5;
  const TuningCase back = parse_case(case_toml(c), "printed");
  EXPECT_EQ(back.controller.mode, ControllerMode::discrete);
  EXPECT_EQ(back.controller.u_min, -0.25);
  EXPECT_EQ(back.controller.u_max, 3.5);
  EXPECT_EQ(back.experiment.sample_time, c.experiment.sample_time);
}

TEST(PlantCase, RefusesANegativeOrUnusableGain) {
  OpenLoopProbe probe;
  probe.gain = -1.5;
  probe.time_scale = 2.0;
  try {
    case_for_plant("-1.5/(2*s+1)", probe, TuningSpec::balanced);
    ADD_FAILURE() << "accepted";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("negative (K = -1.5)"), std::string::npos) << e.what();
  }
  probe.gain = 1.0;
  probe.time_scale = 0.0;
  EXPECT_THROW(case_for_plant("1/(s+1)", probe, TuningSpec::balanced), std::invalid_argument);
  EXPECT_EQ(parse_tuning_spec("robust"), TuningSpec::robust);
  EXPECT_EQ(parse_tuning_spec("Robust"), std::nullopt);
}

}  // namespace
}  // namespace uslc
