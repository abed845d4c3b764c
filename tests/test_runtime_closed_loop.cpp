// The runtime learning inside a loop ticking at 1 kHz, against the offline tuner (uslc::tune) on
// the same plant with the same cost: G1, G2A, G2B (cases/) and the pendulum of class (1). The
// runtime's final gains are scored by the offline experiment (discrete PID at 1 ms, the case's
// window), so both numbers are the same J of the same experiment. Target: within 10 %.

#include <gtest/gtest.h>

#include <cstdio>
#include <string>

#include "runtime/loop.hpp"
#include "uslc/experiment/step_experiment.hpp"
#include "uslc/metrics/evaluation.hpp"
#include "uslc/policy/policy.hpp"
#include "uslc/runtime/host.hpp"
#include "uslc/tuning/runtime_learning.hpp"
#include "uslc/tuning/case_file.hpp"
#include "uslc/methods/case_runner.hpp"
#include "uslc/tuning/environment.hpp"
#include "uslc/tuning/tuner.hpp"

namespace {

using namespace uslc;
namespace rt = uslc::runtime;

constexpr double kDt = 1e-3;

double offline_cost(const Plant& plant, const PidSettings& controller, const PidGains& gains,
                    const ExperimentSettings& ex, const TunerSettings& ts) {
  PidSettings c = controller;
  c.gains = gains;
  const StepResponse r = run_step_experiment(plant, c, ex);
  EvaluationOptions eo;
  eo.cost = ts.cost;
  const StepEvaluation e =
      evaluate_response(r.sampled(), eo);
  return tuning_cost(e, ts, r.duration - r.t0, r.amplitude);
}

struct Outcome {
  double initial = 0, offline = 0, runtime = 0, runtime_own = 0;
  int offline_cycles = 0, runtime_cycles = 0;
  std::string offline_stop;
  int runtime_stop = 0;
  double first_window = -1;  //!< the runtime's own J of its first window
  rt::Status status = rt::Status::idle;
  double simulated_seconds = 0;
};

Outcome compare(const std::string& case_file) {
  const TuningCase tc = test::load_repo_case(case_file);
  const Plant plant = make_plant(tc);
  const PidSettings controller = make_controller(tc);
  ExperimentSettings ex = make_experiment(tc);
  ex.mode = ControllerMode::discrete;  // the runtime is a digital PID at 1 kHz
  ex.sample_time = kDt;
  // The offline tuner with the runtime's refinement (Nelder–Mead; the offline default, the
  // least-squares trust region, later descents and model proposals, is compared in
  // docs/RUNTIME.md): same algorithm, two machines.
  TunerSettings ts = make_tuner_settings(tc);
  ts.refinement = TunerSettings::Refinement::nelder_mead;
  ts.descents.kd_factor = 0.0;  // the runtime has no second descent
  ts.max_sensitivity = 0.0;         // nor a robustness check
  ts.model.proposals = 0;           // nor model proposals
  const Policy policy = Policy::load(std::string(USLC_SOURCE_DIR) + "/models/uslc-policy.json");

  Outcome o;
  o.initial = offline_cost(plant, controller, controller.gains, ex, ts);
  SimulatedEnvironment env(plant, controller, ex);
  const Predictor predictor = [&policy](std::span<const double, kFeatureCount> f,
                                        std::span<double, 3> d) { policy.predict(f, d); };
  const TuningResult off = tune(env, predictor, policy.label_space(), controller.gains, ts);
  o.offline = off.best_cost;
  o.offline_cycles = off.cycles;
  o.offline_stop = stop_text(off);

  rt::Settings<double> s;
  s.pid = rt::pid_config<double>(controller);
  s.sample_time = kDt;
  s.amplitude = ex.amplitude;
  s.window = ex.duration - ex.t0;
  s.learning = rt::learning<double>(ts);
  s.safety = rt::safety<double>(ts.safety);
  rt::HostSelfTuningPid<double> loop(s, policy);
  test::TickingPlant p(plant, kDt);
  EXPECT_TRUE(loop.start());
  long k = 0;
  // Each cycle takes a window, a rest of two windows and the wait for calm (long on G2's slow
  // dipole): allow 20 windows per cycle of simulated time.
  const long max_ticks = static_cast<long>(20.0 * (ts.max_cycles + 2) * s.window / kDt);
  for (; k < max_ticks && loop.tuning(); ++k) {
    p.advance(loop.update(0.0, p.output(), kDt));
    if (o.first_window < 0 && loop.counters().cycles == 1) o.first_window = loop.last_cost();
  }
  o.simulated_seconds = k * kDt;
  o.status = loop.status();
  o.runtime_cycles = static_cast<int>(loop.counters().cycles);
  o.runtime_own = loop.best_cost();
  o.runtime_stop = static_cast<int>(loop.stop_reason());
  std::printf("[runtime] failure %d, unsettled windows %u, aborted %u, Nelder-Mead starts %u (%u windows)\n",
              int(loop.failure()), loop.counters().unsettled, loop.counters().windows_aborted,
              loop.counters().refinements, loop.counters().refine_windows);
  std::printf("[runtime] aborts by reason:");
  for (int i = 0; i < rt::kAbortReasons; ++i)
    if (loop.counters().aborts[i] > 0)
      std::printf(" %s %u", rt::to_string(static_cast<rt::AbortReason>(i)), loop.counters().aborts[i]);
  std::printf(", over the overshoot bound %u\n", loop.counters().over_bound);
  const rt::Gains<double> g = loop.best_gains();
  o.runtime = offline_cost(plant, controller, {g.kp, g.ki, g.kd, g.n}, ex, ts);
  std::printf(
      "[runtime] %s: initial J %.5g | offline tune J %.5g in %d cycles (%s) | runtime J %.5g "
      "(own %.5g) in %d cycles (stop %d, status %s), %.0f s simulated, gains (%.5g, %.5g, %.5g) "
      "| ratio %.4f\n",
      case_file.c_str(), o.initial, o.offline, o.offline_cycles, o.offline_stop.c_str(), o.runtime,
      o.runtime_own, o.runtime_cycles, o.runtime_stop, rt::to_string(o.status),
      o.simulated_seconds, g.kp, g.ki, g.kd, o.runtime / o.offline);
  return o;
}

void expect_within_ten_percent(const Outcome& o) {
  // The first window starts from exact rest, as the offline experiment: the same J (the times
  // are sums of dt in the runtime, k*ts offline, hence not bit-equal).
  EXPECT_NEAR(o.first_window, o.initial, 1e-9 * o.initial);
  EXPECT_EQ(o.status, rt::Status::done);
  EXPECT_LT(o.runtime, o.initial);
  EXPECT_LE(o.runtime, 1.10 * o.offline) << "runtime J " << o.runtime << " vs offline " << o.offline;
}

// Measured 2026-12-14 (Nelder–Mead refinement, rest of two windows, windows measured from the
// loop's output at their start): runtime J / offline J = 1.013 (G1), 0.956 (G2A), 0.960 (G2B),
// 1.097 (pendulum; 0.981 before the offline tuner's sensitivity rule lowered its J from 0.00963
// to 0.00861); docs/RUNTIME.md has how each change moved them.
TEST(RuntimeClosedLoop, G1WithinTenPercentOfTheOfflineTuner) {
  expect_within_ten_percent(compare("g1-paper.toml"));
}
TEST(RuntimeClosedLoop, G2AWithinTenPercentOfTheOfflineTuner) {
  expect_within_ten_percent(compare("g2a.toml"));
}
TEST(RuntimeClosedLoop, G2BWithinTenPercentOfTheOfflineTuner) {
  expect_within_ten_percent(compare("g2b.toml"));
}
TEST(RuntimeClosedLoop, PendulumWithinTenPercentOfTheOfflineTuner) {
  expect_within_ten_percent(compare("pendulum.toml"));
}

}  // namespace
