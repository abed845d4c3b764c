// Tuning cases in TOML (docs/CASES.md): the shipped cases, the schema's checks and messages,
// defaults, and the plants, settings and morphing schedules built from a case.

#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <chrono>
#include <filesystem>
#include <fstream>
#include <set>
#include <string>

#include "uslc/experiment/step_experiment.hpp"
#include "uslc/metrics/evaluation.hpp"
#include "uslc/plant/transfer_function.hpp"
#include "uslc/plant/uncertainty.hpp"
#include "uslc/tuning/case_file.hpp"
#include "uslc/methods/case_runner.hpp"

namespace {

namespace fs = std::filesystem;
using uslc::parse_case;
using uslc::TuningCase;

const fs::path kCases = fs::path(USLC_SOURCE_DIR) / "cases";

//! A minimal valid case with `extra` appended (TOML tables may follow in any order).
const char* const kMinimal = R"toml(
[plant]
transfer_function = "8/(s^2+0.878*s+21.5)"
[controller]
kp = 90
ki = 3
kd = 1
[experiment]
duration = 2.0
sample_time = 5e-4
)toml";

//! The message of the std::invalid_argument parse_case must throw.
std::string error_of(const std::string& text, const std::string& source = "cases/g1.toml") {
  try {
    parse_case(text, source);
  } catch (const std::invalid_argument& e) {
    return e.what();
  }
  ADD_FAILURE() << "accepted:\n" << text;
  return "";
}

//! kMinimal with `from` replaced by `to` (which must occur).
std::string edited(const std::string& from, const std::string& to) {
  std::string text = kMinimal;
  const std::size_t at = text.find(from);
  EXPECT_NE(at, std::string::npos) << from;
  if (at != std::string::npos) text.replace(at, from.size(), to);
  return text;
}

#define EXPECT_CONTAINS(text, part) \
  EXPECT_NE(std::string(text).find(part), std::string::npos) << "message: " << (text)

std::vector<fs::path> case_files() {
  std::vector<fs::path> files;
  for (const auto& entry : fs::directory_iterator(kCases))
    if (entry.path().extension() == ".toml") files.push_back(entry.path());
  std::sort(files.begin(), files.end());
  return files;
}

TEST(CaseFile, EveryShippedCaseLoadsAndRuns) {
  const std::vector<fs::path> files = case_files();
  std::set<std::string> names;
  for (const fs::path& f : files) names.insert(f.stem().string());
  for (const char* expected :
       {"g1-paper", "g1-90-10-10", "g1-10-1-1", "g2a", "g2b", "morphing", "pendulum"})
    EXPECT_TRUE(names.count(expected)) << expected;
  for (const fs::path& f : files) {
    SCOPED_TRACE(f.string());
    const TuningCase c = uslc::load_case(f);
    EXPECT_EQ(c.name, f.stem().string());
    EXPECT_EQ(c.source, f.string());
    const uslc::Plant plant = uslc::make_plant(c);
    const uslc::PidSettings pid = uslc::make_controller(c);
    const uslc::ExperimentSettings s = uslc::make_experiment(c);
    // The initial gains keep the loop (with the biased plant) stable: no divergence, and for
    // LTI plants every closed-loop pole in the left half plane.
    const uslc::StepResponse r = uslc::run_step_experiment(plant, pid, s);
    EXPECT_FALSE(r.diverged);
    if (plant.is_lti()) {
      const uslc::StateSpace loop = uslc::closed_loop_state_space(plant.lti(), pid);
      for (const auto& p : loop.a.eigenvalues()) EXPECT_LT(p.real(), 0.0) << p;
    }
    // The samples resolve the target's times, and the cost is defined.
    EXPECT_GE(c.target.values.settling_time / s.sample_time, 40.0);
    const std::size_t samples = r.t.size();
    EXPECT_GE(samples, 500u);
    EXPECT_LE(samples, 5001u);
    uslc::EvaluationOptions eo;
    eo.cost = uslc::make_cost_options(c);
    const auto e = uslc::evaluate_response(r.sampled(), eo);
    EXPECT_TRUE(std::isfinite(e.cost));
    EXPECT_GT(e.cost, c.learning.threshold);  // the initial gains leave something to learn
    for (const auto& [at, p] : uslc::make_morphing_schedule(c)) {
      EXPECT_GT(at, 0);
      EXPECT_FALSE(uslc::run_step_experiment(p, pid, s).diverged);
    }
  }
}

TEST(CaseFile, PaperCaseG1) {
  const TuningCase c = uslc::load_case(kCases / "g1-paper.toml");
  EXPECT_EQ(*c.plant.transfer_function, "8/(s^2+0.878*s+21.5)");
  EXPECT_EQ(c.plant.uncertainty, 0.0);
  EXPECT_EQ(c.controller.gains.kp, 90.0);
  EXPECT_EQ(c.controller.gains.ki, 3.0);
  EXPECT_EQ(c.controller.gains.kd, 1.0);
  EXPECT_EQ(c.controller.gains.n, 100.0);
  EXPECT_EQ(c.target.indicators, uslc::IndicatorSet::paper);
  EXPECT_EQ(c.target.values.overshoot, 0.0055);
  EXPECT_EQ(c.target.values.rise_time, 0.034);
  EXPECT_EQ(c.learning.method, uslc::LearningMethod::uslc);
  const uslc::Plant plant = uslc::make_plant(c);
  const auto tf = plant.transfer_function();
  ASSERT_TRUE(tf.has_value());
  EXPECT_EQ(tf->num, std::vector<double>{8.0});
  EXPECT_EQ(tf->den, (std::vector<double>{1.0, 0.878, 21.5}));
  EXPECT_EQ(uslc::load_case(kCases / "g1-90-10-10.toml").controller.gains.kd, 10.0);
  EXPECT_EQ(uslc::load_case(kCases / "g1-10-1-1.toml").controller.gains.kp, 10.0);
}

TEST(CaseFile, SimulatedG1TuneIsAffordable) {
  // 100 experiments of the G1 case (what a full tune runs) take well under a second.
  const TuningCase c = uslc::load_case(kCases / "g1-paper.toml");
  const uslc::Plant plant = uslc::make_plant(c);
  uslc::PidSettings pid = uslc::make_controller(c);
  const uslc::ExperimentSettings s = uslc::make_experiment(c);
  uslc::StepResponse r;
  const auto start = std::chrono::steady_clock::now();
  for (int i = 0; i < 100; ++i) {
    pid.gains.kp = 30.0 + i;
    uslc::run_step_experiment(plant, pid, s, r);
  }
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  EXPECT_LT(seconds, 1.0);
}

TEST(CaseFile, Defaults) {
  const TuningCase c = parse_case(kMinimal, "minimal.toml");
  EXPECT_EQ(c.name, "minimal");
  EXPECT_EQ(c.description, "");
  EXPECT_EQ(c.controller.gains.n, 100.0);
  EXPECT_EQ(c.controller.mode, uslc::ControllerMode::continuous);
  EXPECT_EQ(c.controller.u_min, -std::numeric_limits<double>::infinity());
  EXPECT_EQ(c.controller.u_max, std::numeric_limits<double>::infinity());
  EXPECT_EQ(c.controller.anti_windup, uslc::AntiWindup::clamping);
  EXPECT_EQ(c.experiment.amplitude, 1.0);
  EXPECT_EQ(c.experiment.t0, 0.0);
  EXPECT_EQ(c.experiment.noise_std, 0.0);
  EXPECT_EQ(c.target.indicators, uslc::IndicatorSet::paper);
  EXPECT_EQ(c.target.values.overshoot, 0.0055);
  EXPECT_EQ(c.target.values.error, 0.01);
  EXPECT_EQ(c.target.values.rise_time, 0.034);
  EXPECT_EQ(c.target.values.settling_time, 0.021);
  EXPECT_EQ(c.target.weights.a, 0.6);
  EXPECT_EQ(c.target.weights.b, 0.3);
  EXPECT_EQ(c.target.weights.c, 0.2);
  EXPECT_EQ(c.target.weights.d, 0.3);
  EXPECT_EQ(c.target.scale, uslc::CostScale::absolute);
  EXPECT_EQ(c.learning.method, uslc::LearningMethod::uslc);
  EXPECT_EQ(c.learning.cycles, 100);
  EXPECT_EQ(c.learning.alpha, 0.1);
  EXPECT_EQ(c.learning.threshold, 0.01);
  EXPECT_EQ(c.learning.policy, fs::path("models/uslc-policy.json"));
  EXPECT_EQ(c.learning.refinement, uslc::CaseRefinement::least_squares);
  EXPECT_EQ(c.learning.second_start, 4.0);
  EXPECT_EQ(c.learning.second_start_pi, 1.5);
  EXPECT_EQ(c.learning.descents, 6);
  EXPECT_EQ(c.learning.model_proposals, 8);
  EXPECT_TRUE(c.learning.stop_at_target);
  EXPECT_TRUE(uslc::make_tuner_settings(c).stop_when_target_met);
  EXPECT_EQ(c.learning.overshoot_limit, std::numeric_limits<double>::infinity());  // none
  EXPECT_EQ(uslc::make_tuner_settings(c).overshoot_limit, std::numeric_limits<double>::infinity());
  EXPECT_EQ(c.plant.uncertainty, 0.0);
  EXPECT_EQ(c.plant.seed, 0u);
  EXPECT_TRUE(c.morphing.empty());
  const uslc::CostOptions o = uslc::make_cost_options(c);
  EXPECT_EQ(o.window, 2.0);
  EXPECT_EQ(o.amplitude, 1.0);
}

TEST(CaseFile, EveryKeyIsRead) {
  const std::string text = R"toml(
name = "everything"
description = "all keys"
[plant]
transfer_function = "1/(s+1)^2"
uncertainty = 0.1
seed = 9
[controller]
kp = 2
ki = 1.5
kd = 0.25
n = 50
mode = "discrete"
ts = 0.01
u_min = -5
u_max = 5.5
anti_windup = "back-calculation"
setpoint_weight_p = 0.5
setpoint_weight_d = 0.0
[experiment]
amplitude = -2
t0 = 0.5
duration = 8
noise_std = 0.01
noise_seed = 4
noise_time = 0.05
drift = -0.001
quantum = 0.002
disturbance = 0.2
disturbance_time = 4
actuator_min = -10
actuator_max = 10
divergence_limit = 1e3
[target]
indicators = "standard"
overshoot = 0.02
error = 0.02
rise_time = 1.0
settling_time = 3.0
scale = "relative"
settling_band = 0.05
[weights]
a = 1
b = 2
c = 3
d = 4
[learning]
method = "nelder-mead"
cycles = 40
alpha = 0.2
threshold = 0.05
policy = "/tmp/p.json"
refinement = "probes"
second_start = 0
second_start_pi = 2
descents = 2
model_proposals = 0
stop_at_target = false
overshoot_limit = 0.04
[morphing]
schedule = [{at_experiment = 10, transfer_function = "2/(s+1)^2"},
            {at_experiment = 20, nonlinear = {f = "-x1 - x2", w = 2}, uncertainty = 0.0}]
)toml";
  const TuningCase c = parse_case(text, "all.toml");
  EXPECT_EQ(c.name, "everything");
  EXPECT_EQ(c.description, "all keys");
  EXPECT_EQ(c.plant.seed, 9u);
  EXPECT_EQ(c.controller.mode, uslc::ControllerMode::discrete);
  EXPECT_EQ(c.experiment.sample_time, 0.01);  // from [controller] ts
  EXPECT_EQ(c.controller.anti_windup, uslc::AntiWindup::back_calculation);
  EXPECT_EQ(c.controller.setpoint_weight_d, 0.0);
  const uslc::PidSettings pid = uslc::make_controller(c);
  EXPECT_EQ(pid.gains.n, 50.0);
  EXPECT_EQ(pid.u_min, -5.0);
  EXPECT_EQ(pid.u_max, 5.5);
  EXPECT_EQ(pid.setpoint_weight_p, 0.5);
  const uslc::ExperimentSettings s = uslc::make_experiment(c);
  EXPECT_EQ(s.mode, uslc::ControllerMode::discrete);
  EXPECT_EQ(s.amplitude, -2.0);
  EXPECT_EQ(s.t0, 0.5);
  EXPECT_EQ(s.noise_seed, 4u);
  EXPECT_EQ(s.noise_time, 0.05);
  EXPECT_EQ(s.drift, -0.001);
  EXPECT_EQ(s.quantum, 0.002);
  EXPECT_EQ(s.disturbance_time, 4.0);
  EXPECT_EQ(s.actuator_max, 10.0);
  EXPECT_EQ(s.divergence_limit, 1e3);
  EXPECT_EQ(c.target.indicators, uslc::IndicatorSet::standard);
  EXPECT_EQ(c.target.values.overshoot, 0.02);
  EXPECT_EQ(c.target.scale, uslc::CostScale::relative);
  EXPECT_EQ(c.target.settling_band, 0.05);
  EXPECT_EQ(c.target.weights.d, 4.0);
  EXPECT_EQ(c.learning.method, uslc::LearningMethod::nelder_mead);
  EXPECT_EQ(uslc::to_string(c.learning.method), "nelder-mead");
  EXPECT_EQ(c.learning.cycles, 40);
  EXPECT_EQ(c.learning.policy, fs::path("/tmp/p.json"));
  EXPECT_EQ(c.learning.refinement, uslc::CaseRefinement::probes);
  EXPECT_EQ(c.learning.overshoot_limit, 0.04);
  EXPECT_EQ(uslc::make_tuner_settings(c).overshoot_limit, 0.04);
  EXPECT_EQ(uslc::make_tuner_settings(c).refinement, uslc::TunerSettings::Refinement::probes);
  EXPECT_EQ(uslc::make_tuner_settings(c).descents.kd_factor, 0.0);
  EXPECT_EQ(uslc::make_tuner_settings(c).descents.pi_factor, 2.0);
  EXPECT_EQ(uslc::make_tuner_settings(c).descents.count, 2);
  EXPECT_EQ(uslc::make_tuner_settings(c).model.proposals, 0);
  EXPECT_FALSE(uslc::make_tuner_settings(c).stop_when_target_met);
  ASSERT_EQ(c.morphing.size(), 2u);
  EXPECT_EQ(c.morphing[0].at_experiment, 10);
  EXPECT_EQ(c.morphing[0].plant.uncertainty, 0.1);  // inherited from [plant]
  EXPECT_EQ(c.morphing[0].plant.seed, 9u);
  EXPECT_EQ(c.morphing[1].plant.uncertainty, 0.0);
  ASSERT_TRUE(c.morphing[1].plant.nonlinear.has_value());
  EXPECT_EQ(c.morphing[1].plant.nonlinear->w, 2.0);
  const auto schedule = uslc::make_morphing_schedule(c);
  ASSERT_EQ(schedule.size(), 2u);
  EXPECT_EQ(schedule[0].first, 10);
  EXPECT_TRUE(schedule[0].second.is_lti());
  EXPECT_FALSE(schedule[1].second.is_lti());
}

TEST(CaseFile, ArrayOfTablesScheduleAndSubtablePlant) {
  // The same schema in TOML's other spellings: [plant.nonlinear] and [[morphing.schedule]].
  const std::string text = R"toml(
[plant.nonlinear]
f = "-9.81*sin(x1) - 0.5*x2"
x0 = [0.1, 0]
[controller]
kp = 20
ki = 5
kd = 2
[experiment]
duration = 5
sample_time = 0.01
[[morphing.schedule]]
at_experiment = 3
nonlinear = {f = "-4*sin(x1) - 0.5*x2"}
)toml";
  const TuningCase c = parse_case(text, "p.toml");
  ASSERT_TRUE(c.plant.nonlinear.has_value());
  EXPECT_EQ(c.plant.nonlinear->w, 1.0);
  EXPECT_EQ(c.plant.nonlinear->x0[0], 0.1);
  ASSERT_EQ(c.morphing.size(), 1u);
  EXPECT_EQ(c.morphing[0].plant.nonlinear->f, "-4*sin(x1) - 0.5*x2");
}

TEST(CaseFile, WrongTypesNameTheKey) {
  EXPECT_EQ(error_of(edited("kp = 90", "kp = \"90\"")),
            "cases/g1.toml: [controller] kp: expected a number, got string (line 5)");
  EXPECT_CONTAINS(error_of(edited("duration = 2.0", "duration = true")),
                  "cases/g1.toml: [experiment] duration: expected a number, got boolean");
  EXPECT_CONTAINS(error_of(std::string(kMinimal) + "[learning]\ncycles = 10.5\n"),
                  "[learning] cycles: expected an integer, got float");
  EXPECT_CONTAINS(error_of(std::string(kMinimal) + "[learning]\nmethod = 3\n"),
                  "[learning] method: expected a string, got integer");
  EXPECT_CONTAINS(error_of("target = 5\n" + std::string(kMinimal)),
                  "cases/g1.toml: target: expected a table, got integer");
  EXPECT_CONTAINS(
      error_of(edited("transfer_function = \"8/(s^2+0.878*s+21.5)\"", "transfer_function = 8")),
      "[plant] transfer_function: expected a string, got integer");
  EXPECT_CONTAINS(error_of(std::string(kMinimal) + "[morphing]\nschedule = [1]\n"),
                  "[morphing] schedule[0]: expected a table, got integer");
}

TEST(CaseFile, UnknownKeysAtEveryLevel) {
  EXPECT_EQ(error_of(std::string(kMinimal) + "[learning]\ncyles = 10\n"),
            "cases/g1.toml: unknown key [learning] cyles (line 12)");
  EXPECT_CONTAINS(error_of(std::string("seeed = 3\n") + kMinimal), "unknown key seeed");
  EXPECT_CONTAINS(error_of(std::string(kMinimal) + "[controler]\nkp = 1\n"),
                  "unknown key controler");
  EXPECT_CONTAINS(error_of(edited("kd = 1", "kd = 1\nkf = 2")), "unknown key [controller] kf");
  EXPECT_CONTAINS(error_of(edited("transfer_function = \"8/(s^2+0.878*s+21.5)\"",
                                  "nonlinear = {f = \"-x1\", ww = 1}")),
                  "unknown key [plant.nonlinear] ww");
  EXPECT_CONTAINS(
      error_of(std::string(kMinimal) +
               "[morphing]\nschedule = [{at_experiment = 4, transfer_function = \"1/(s+1)\", "
               "sed = 1}]\n"),
      "unknown key [morphing] schedule[0] sed");
  EXPECT_CONTAINS(error_of(std::string(kMinimal) + "[morphing]\nschedul = []\n"),
                  "[morphing] schedule: missing");
}

TEST(CaseFile, MissingRequiredKeys) {
  EXPECT_CONTAINS(error_of(edited("kp = 90\n", "")),
                  "cases/g1.toml: [controller] kp: missing");
  EXPECT_CONTAINS(error_of(edited("duration = 2.0\n", "")), "[experiment] duration: missing");
  EXPECT_CONTAINS(error_of(edited("sample_time = 5e-4\n", "")),
                  "[experiment] sample_time: missing");
  EXPECT_CONTAINS(error_of(edited("transfer_function = \"8/(s^2+0.878*s+21.5)\"", "")),
                  "[plant]: missing the plant");
  EXPECT_CONTAINS(error_of("[controller]\nkp = 1\nki = 0\nkd = 0\n[experiment]\nduration = 1\n"
                           "sample_time = 0.1\n"),
                  "[plant]: missing");
  EXPECT_CONTAINS(error_of(edited("transfer_function = \"8/(s^2+0.878*s+21.5)\"",
                                  "nonlinear = {w = 1}")),
                  "[plant.nonlinear] f: missing");
  EXPECT_CONTAINS(error_of(std::string(kMinimal) + "[target]\nindicators = \"standard\"\n"),
                  "[target] overshoot: missing (required with indicators = \"standard\"");
  EXPECT_CONTAINS(
      error_of(std::string(kMinimal) + "[morphing]\nschedule = [{transfer_function = \"1/s\"}]\n"),
      "[morphing] schedule[0] at_experiment: missing");
}

TEST(CaseFile, InvalidValues) {
  EXPECT_CONTAINS(error_of(edited("duration = 2.0", "duration = -1")),
                  "[experiment] duration: must be finite and > 0, got -1");
  EXPECT_CONTAINS(error_of(edited("sample_time = 5e-4", "sample_time = 0")),
                  "[experiment] sample_time: must be finite and > 0, got 0");
  EXPECT_CONTAINS(error_of(edited("kd = 1", "kd = 1\nn = 0")),
                  "[controller] n: must be finite and > 0, got 0");
  EXPECT_CONTAINS(error_of(edited("kd = 1", "kd = nan")), "[controller] kd: expected a number, got nan");
  EXPECT_CONTAINS(error_of(edited("kd = 1", "kd = inf")), "[controller] kd: must be finite");
  EXPECT_CONTAINS(error_of(edited("[controller]", "uncertainty = 1.0\n[controller]")),
                  "[plant] uncertainty: must be in [0, 1), got 1");
  EXPECT_CONTAINS(error_of(edited("[controller]", "uncertainty = -0.1\n[controller]")),
                  "[plant] uncertainty: must be in [0, 1)");
  EXPECT_CONTAINS(error_of(edited("[controller]", "seed = -3\n[controller]")),
                  "[plant] seed: must be >= 0, got -3");
  EXPECT_CONTAINS(error_of(edited("kd = 1", "kd = 1\nmode = \"digital\"")),
                  "[controller] mode: expected one of \"continuous\", \"discrete\", got \"digital\"");
  EXPECT_CONTAINS(error_of(edited("kd = 1", "kd = 1\nts = 0.01")),
                  "[controller] ts: only for mode = \"discrete\"");
  EXPECT_CONTAINS(error_of(edited("kd = 1", "kd = 1\nmode = \"discrete\"\nts = 0.01")),
                  "[experiment] sample_time: must equal [controller] ts");
  EXPECT_CONTAINS(error_of(edited("kd = 1", "kd = 1\nu_min = 5\nu_max = 1")),
                  "[controller] u_max: must be > u_min");
  EXPECT_CONTAINS(error_of(edited("duration = 2.0", "duration = 2.0\nt0 = 2.0")),
                  "[experiment] t0: must be < duration");
  EXPECT_CONTAINS(error_of(edited("duration = 2.0", "duration = 2.0\nt0 = 0.00025")),
                  "cases/g1.toml: experiment: step time t0 must be a multiple of the sample time");
  EXPECT_CONTAINS(error_of(edited("duration = 2.0", "duration = 2.0\namplitude = 0")),
                  "[experiment] amplitude: must not be 0");
  EXPECT_CONTAINS(error_of(std::string(kMinimal) + "[target]\nrise_time = 0\n"),
                  "[target] rise_time: must be finite and > 0");
  EXPECT_CONTAINS(error_of(std::string(kMinimal) + "[target]\nindicators = \"fancy\"\n"),
                  "[target] indicators: expected one of \"paper\", \"standard\", got \"fancy\"");
  EXPECT_CONTAINS(error_of(std::string(kMinimal) + "[target]\nsettling_band = 0.05\n"),
                  "[target] settling_band: only for indicators = \"standard\"");
  EXPECT_CONTAINS(error_of(std::string(kMinimal) + "[weights]\na = 0\nb = 0\nc = 0\nd = 0\n"),
                  "[weights]: the weights must not all be 0");
  EXPECT_CONTAINS(error_of(std::string(kMinimal) + "[weights]\na = -1\n"),
                  "[weights] a: must be finite and >= 0");
  EXPECT_CONTAINS(error_of(std::string(kMinimal) + "[learning]\nmethod = \"genetic\"\n"),
                  "[learning] method: expected one of \"uslc\", \"nelder-mead\", \"bobyqa\", "
                  "\"random\", \"ziegler-nichols\", \"simc\", \"amigo\", \"mrac\", got \"genetic\"");
  EXPECT_CONTAINS(error_of(std::string(kMinimal) + "[learning]\ncycles = 0\n"),
                  "[learning] cycles: must be in [1, 1000000], got 0");
  EXPECT_CONTAINS(error_of(std::string(kMinimal) + "[learning]\nalpha = 0\n"),
                  "[learning] alpha: must be finite and > 0");
  EXPECT_CONTAINS(error_of(std::string(kMinimal) + "[learning]\nthreshold = -1\n"),
                  "[learning] threshold: must be finite and >= 0");
  EXPECT_CONTAINS(error_of(std::string(kMinimal) + "[learning]\nrefinement = \"newton\"\n"),
                  "[learning] refinement: expected one of \"least-squares\", \"nelder-mead\", "
                  "\"bobyqa\", \"probes\", got \"newton\"");
  EXPECT_CONTAINS(error_of(std::string(kMinimal) + "[learning]\nsecond_start = -4\n"),
                  "[learning] second_start: must be finite and >= 0");
  EXPECT_CONTAINS(error_of(std::string(kMinimal) + "[learning]\nsecond_start_pi = 0\n"),
                  "[learning] second_start_pi: must be finite and > 0");
  EXPECT_CONTAINS(error_of(std::string(kMinimal) + "[learning]\ndescents = 0\n"),
                  "[learning] descents: must be in [1, 1000], got 0");
  EXPECT_CONTAINS(error_of(std::string(kMinimal) + "[learning]\nmodel_proposals = -1\n"),
                  "[learning] model_proposals: must be in [0, 1000], got -1");
  EXPECT_CONTAINS(error_of(std::string(kMinimal) + "[learning]\ndescents = 2.5\n"),
                  "[learning] descents: expected an integer");
  EXPECT_CONTAINS(error_of(std::string(kMinimal) + "[learning]\novershoot_limit = -0.01\n"),
                  "[learning] overshoot_limit: must be finite and >= 0 (a fraction of the step), got -0.01");
  EXPECT_CONTAINS(error_of(std::string(kMinimal) + "[learning]\nstop_at_target = 1\n"),
                  "[learning] stop_at_target: expected true or false, got integer");
  EXPECT_CONTAINS(error_of(std::string(kMinimal) + "[learning]\npolicy = \"\"\n"),
                  "[learning] policy: must not be empty");
}

TEST(CaseFile, BadPlants) {
  EXPECT_CONTAINS(error_of(edited("8/(s^2+0.878*s+21.5)", "8/(s^2+0.878*s+")),
                  "[plant] transfer_function: \"8/(s^2+0.878*s+\": at position");
  EXPECT_CONTAINS(error_of(edited("8/(s^2+0.878*s+21.5)", "(s+1)/(s+2)")),
                  "[plant] transfer_function: must be strictly proper");
  EXPECT_CONTAINS(error_of(edited("8/(s^2+0.878*s+21.5)", "s^2/(s+2)")),
                  "[plant] transfer_function: \"s^2/(s+2)\":");
  EXPECT_CONTAINS(error_of(edited("transfer_function = \"8/(s^2+0.878*s+21.5)\"",
                                  "transfer_function = \"1/(s+1)\"\nnonlinear = {f = \"-x1\"}")),
                  "[plant]: give either transfer_function or nonlinear, not both");
  EXPECT_CONTAINS(error_of(edited("transfer_function = \"8/(s^2+0.878*s+21.5)\"",
                                  "nonlinear = {f = \"-x1 + y\"}")),
                  "[plant.nonlinear] f:");
  EXPECT_CONTAINS(error_of(edited("transfer_function = \"8/(s^2+0.878*s+21.5)\"",
                                  "nonlinear = {f = \"-x1\", w = 0}")),
                  "[plant.nonlinear] w: must be finite and > 0, got 0");
  EXPECT_CONTAINS(error_of(edited("transfer_function = \"8/(s^2+0.878*s+21.5)\"",
                                  "nonlinear = {f = \"-x1\", x0 = [1]}")),
                  "[plant.nonlinear] x0: expected 2 numbers [x1, x2], got 1");
  EXPECT_CONTAINS(
      error_of(std::string(kMinimal) +
               "[morphing]\nschedule = [{at_experiment = 5, transfer_function = \"1/(s+1)\"},"
               " {at_experiment = 5, transfer_function = \"1/(s+2)\"}]\n"),
      "[morphing] schedule[1] at_experiment: must increase along the schedule, got 5 after 5");
  EXPECT_CONTAINS(
      error_of(std::string(kMinimal) +
               "[morphing]\nschedule = [{at_experiment = 0, transfer_function = \"1/(s+1)\"}]\n"),
      "[morphing] schedule[0] at_experiment: must be >= 1, got 0");
}

TEST(CaseFile, ZeroPlantsAreRefused) {
  for (const char* zero : {"0", "0*s", "s-s", "0/(s+1)"}) {
    SCOPED_TRACE(zero);
    EXPECT_CONTAINS(error_of(edited("8/(s^2+0.878*s+21.5)", zero)),
                    "[plant] transfer_function: \"" + std::string(zero) + "\" is zero");
    EXPECT_CONTAINS(
        error_of(std::string(kMinimal) +
                 "[morphing]\nschedule = [{at_experiment = 5, "
                 "transfer_function = \"" +
                 zero + "\"}]\n"),
        "[morphing] schedule[0] transfer_function: \"" + std::string(zero) + "\" is zero");
  }
  // A nonlinear plant has w > 0: f = 0 is a double integrator, not a zero plant.
  EXPECT_NO_THROW(parse_case(
      edited("transfer_function = \"8/(s^2+0.878*s+21.5)\"", "nonlinear = {f = \"0\"}"), "x.toml"));
  EXPECT_CONTAINS(error_of(edited("transfer_function = \"8/(s^2+0.878*s+21.5)\"",
                                  "nonlinear = {f = \"x1=5\"}")),
                  "[plant.nonlinear] f: bad expression 'x1=5': assignment");
}

TEST(CaseFile, LongInputsAreCutInMessages) {
  const std::string long_tf = "8/(s^2+0.878*s+21.5" + std::string(3000, '+') + ")";
  const std::string message = error_of(edited("8/(s^2+0.878*s+21.5)", long_tf));
  EXPECT_CONTAINS(message, "[plant] transfer_function:");
  EXPECT_CONTAINS(message, "characters)");
  EXPECT_LT(message.size(), 400u) << message;
}

TEST(CaseFile, InitialGainsOfMethodUslc) {
  // uslc tunes ln K: a gain <= 0 would never move. 0 on purpose is written fixed = ["kd"].
  const auto run_error = [](const std::string& text) {
    try {
      uslc::RunCaseOptions o;
      uslc::run_case(parse_case(text, "pi.toml"), o);
    } catch (const std::invalid_argument& e) {
      return std::string(e.what());
    }
    ADD_FAILURE() << "accepted";
    return std::string();
  };
  EXPECT_CONTAINS(run_error(edited("kd = 1", "kd = 0")),
                  "pi.toml: [controller] kd = 0: method uslc needs initial gains > 0");
  EXPECT_CONTAINS(run_error(edited("kp = 90", "kp = -90")), "[controller] kp = -90: method uslc");
  EXPECT_CONTAINS(error_of(edited("kd = 1", "kd = 1\nfixed = [\"kd\"]")),
                  "[controller] fixed: only a gain of 0 can be fixed, got kd = 1");
  EXPECT_CONTAINS(error_of(edited("kd = 1", "kd = 0\nfixed = [\"kd\", \"kd\"]")),
                  "[controller] fixed: names kd twice");
  EXPECT_CONTAINS(error_of(edited("kd = 1", "kd = 0\nfixed = [\"n\"]")),
                  "[controller] fixed: expected names among");
  // Fixed on purpose: accepted, and the tuner keeps the gain at 0.
  const TuningCase pi = parse_case(
      edited("kd = 1", "kd = 0\nfixed = [\"kd\"]") + "[learning]\ncycles = 3\npolicy = \"" +
          (fs::path(USLC_SOURCE_DIR) / "models/uslc-policy.json").string() + "\"\n",
      "pi.toml");
  EXPECT_TRUE(pi.controller.fixed[2]);
  const uslc::CaseRun run = uslc::run_case(pi, uslc::RunCaseOptions{});
  EXPECT_EQ(run.result.best_gains.kd, 0.0);
  // Other methods check their own starting points (Nelder-Mead needs > 0 too, and says so).
  EXPECT_NO_THROW(
      parse_case(edited("kd = 1", "kd = 0") + "[learning]\nmethod = \"simc\"\n", "x.toml"));
}

TEST(CaseFile, SyntaxErrorsAndMissingFiles) {
  const std::string message = error_of("[plant\ntransfer_function = 1\n", "broken.toml");
  EXPECT_CONTAINS(message, "broken.toml:1:");
  EXPECT_CONTAINS(message, "TOML syntax error");
  EXPECT_CONTAINS(error_of(std::string(kMinimal) + "[controller]\nkp = 1\n"), "cases/g1.toml:");
  try {
    uslc::load_case(kCases / "no-such-case.toml");
    ADD_FAILURE() << "loaded a missing file";
  } catch (const std::invalid_argument& e) {
    EXPECT_CONTAINS(e.what(), "no-such-case.toml: cannot read the case file");
  }
}

TEST(CaseFile, BiasIsReproducibleFromTheSeed) {
  const std::string biased = edited("[controller]", "uncertainty = 0.2\nseed = 42\n[controller]");
  const uslc::Plant a = uslc::make_plant(parse_case(biased, "a.toml"));
  const uslc::Plant b = uslc::make_plant(parse_case(biased, "b.toml"));
  ASSERT_TRUE(a.transfer_function() && b.transfer_function());
  EXPECT_EQ(a.transfer_function()->num, b.transfer_function()->num);
  EXPECT_EQ(a.transfer_function()->den, b.transfer_function()->den);
  // Exactly apply_relative_bias of the nominal transfer function with that seed.
  const uslc::TransferFunction expected = uslc::apply_relative_bias(
      uslc::parse_transfer_function("8/(s^2+0.878*s+21.5)"), 0.2, 42);
  EXPECT_EQ(a.transfer_function()->num, expected.num);
  EXPECT_EQ(a.transfer_function()->den, expected.den);
  EXPECT_NE(a.transfer_function()->den, (std::vector<double>{1.0, 0.878, 21.5}));
  // Another seed, another plant; no uncertainty, the nominal plant.
  const uslc::Plant c = uslc::make_plant(
      parse_case(edited("[controller]", "uncertainty = 0.2\nseed = 43\n[controller]"), "c"));
  EXPECT_NE(a.transfer_function()->den, c.transfer_function()->den);
  EXPECT_EQ(uslc::make_plant(parse_case(kMinimal, "d")).transfer_function()->den,
            (std::vector<double>{1.0, 0.878, 21.5}));
  // A nonlinear plant: w is biased.
  const TuningCase p = uslc::load_case(kCases / "pendulum.toml");
  uslc::CasePlant biased_pendulum = p.plant;
  biased_pendulum.uncertainty = 0.2;
  biased_pendulum.seed = 5;
  const uslc::Plant nl = uslc::make_plant(biased_pendulum);
  const double w = uslc::apply_relative_bias(std::vector<double>{1.0}, 0.2, 5)[0];
  EXPECT_NE(nl.describe().find(std::to_string(w).substr(0, 5)), std::string::npos)
      << nl.describe() << " w = " << w;
}

TEST(CaseFile, MorphingStagesEqualTheirStandAloneCases) {
  const TuningCase m = uslc::load_case(kCases / "morphing.toml");
  const TuningCase a = uslc::load_case(kCases / "g2a.toml");
  const TuningCase b = uslc::load_case(kCases / "g2b.toml");
  const auto schedule = uslc::make_morphing_schedule(m);
  ASSERT_EQ(schedule.size(), 2u);
  EXPECT_EQ(schedule[0].first, 50);
  EXPECT_EQ(schedule[1].first, 100);
  auto same = [](const uslc::Plant& x, const uslc::Plant& y) {
    return x.transfer_function()->num == y.transfer_function()->num &&
           x.transfer_function()->den == y.transfer_function()->den;
  };
  EXPECT_TRUE(same(uslc::make_plant(m), uslc::make_plant(b)));
  EXPECT_TRUE(same(schedule[0].second, uslc::make_plant(a)));
  EXPECT_TRUE(same(schedule[1].second, uslc::make_plant(b)));
  // G2B stays open-loop unstable under its bias (the constant term keeps its sign).
  const Eigen::VectorXcd poles = uslc::make_plant(b).lti().a.eigenvalues();
  bool unstable = false;
  for (const auto& p : poles) unstable = unstable || p.real() > 0.0;
  EXPECT_TRUE(unstable);
}

}  // namespace
