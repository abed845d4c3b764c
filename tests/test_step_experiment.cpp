// The step experiment: exact closed loops, modes, delay, faults, errors and the batch runner.

#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <limits>

#include "uslc/experiment/batch.hpp"
#include "uslc/experiment/step_experiment.hpp"

namespace uslc {
namespace {

using Poly = std::vector<double>;

Poly multiply(const Poly& a, const Poly& b) {
  Poly out(a.size() + b.size() - 1, 0.0);
  for (std::size_t i = 0; i < a.size(); ++i)
    for (std::size_t j = 0; j < b.size(); ++j) out[i + j] += a[i] * b[j];
  return out;
}
Poly add(Poly a, Poly b) {
  if (a.size() < b.size()) std::swap(a, b);
  for (std::size_t i = 0; i < b.size(); ++i) a[a.size() - b.size() + i] += b[i];
  return a;
}

//! T(s) = C G / (1 + C G) by polynomial arithmetic: independent of closed_loop_state_space.
TransferFunction closed_loop_tf(const TransferFunction& g, const PidGains& k) {
  // C = (Kp s (s+N) + Ki (s+N) + Kd N s^2) / (s (s+N))
  const Poly cn = add(add(multiply({k.kp, 0.0}, {1.0, k.n}), multiply({k.ki}, {1.0, k.n})),
                      {k.kd * k.n, 0.0, 0.0});
  const Poly cd = {1.0, k.n, 0.0};
  const Poly ln = multiply(cn, g.num), ld = multiply(cd, g.den);
  return TransferFunction::from_coefficients(ln, add(ld, ln));
}

ExperimentSettings settings(double ts, double duration) {
  ExperimentSettings s;
  s.sample_time = ts;
  s.duration = duration;
  return s;
}

double max_abs_difference(const std::vector<double>& a, const std::vector<double>& b) {
  EXPECT_EQ(a.size(), b.size());
  double m = 0.0;
  for (std::size_t i = 0; i < std::min(a.size(), b.size()); ++i) m = std::max(m, std::abs(a[i] - b[i]));
  return m;
}

const TransferFunction kG1 = parse_transfer_function("8/(s^2+0.878*s+21.5)");
const TransferFunction kG2A =
    parse_transfer_function("(0.069s^2+8.41s+0.91)/(s^4+25.14s^3+161.8s^2+16.75s+1.28)");

TEST(StepExperiment, ContinuousClosedLoopEqualsClosedLoopTransferFunction) {
  // The reference goes through a companion-form realization of T(s), which loses digits when
  // the loop is stiff (N = 11320): hence the looser bound there.
  struct Case {
    TransferFunction g;
    PidGains gains;
    double tolerance;
  };
  for (const auto& [g, gains, tolerance] : {Case{kG1, {90, 3, 1, 100}, 1e-9},
                                            Case{kG2A, {4, 2, 0.5, 100}, 1e-9},
                                            Case{kG1, {32.17, 18.6, 12.36, 11320}, 1e-7}}) {
    PidSettings pid;
    pid.gains = gains;
    const auto s = settings(0.001, 3.0);
    const StepResponse loop = run_step_experiment(Plant(g), pid, s);
    ExperimentSettings open = s;
    open.open_loop = true;
    const StepResponse reference = run_step_experiment(Plant(closed_loop_tf(g, gains)), pid, open);
    EXPECT_LT(max_abs_difference(loop.y, reference.y), tolerance) << g.to_string();
  }
}

TEST(StepExperiment, ProportionalFirstOrderMatchesAnalytic) {
  // K/(s+1+K): y = K/(1+K) (1 - exp(-(1+K) t)), u = K (1 - y).
  const double k = 3.0;
  PidSettings pid;
  pid.gains = {k, 0, 0, 100};
  const StepResponse r = run_step_experiment(Plant(parse_transfer_function("1/(s+1)")), pid, settings(0.01, 5));
  ASSERT_EQ(r.t.size(), 501u);
  for (std::size_t i = 0; i < r.t.size(); ++i) {
    const double y = k / (1 + k) * (1 - std::exp(-(1 + k) * r.t[i]));
    EXPECT_NEAR(r.y[i], y, 1e-12);
    EXPECT_NEAR(r.u[i], k * (1 - y), 1e-11);
    EXPECT_NEAR(r.e[i], 1 - y, 1e-12);
  }
}

TEST(StepExperiment, OdeLoopAgreesWithExactLoop) {
  // Finite but inactive limits force the ODE path; it must agree with the exact one.
  PidSettings pid;
  pid.gains = {90, 3, 1, 100};
  const auto s = settings(0.001, 2.0);
  const StepResponse exact = run_step_experiment(Plant(kG1), pid, s);
  pid.u_min = -1e9;
  pid.u_max = 1e9;
  const StepResponse ode = run_step_experiment(Plant(kG1), pid, s);
  EXPECT_LT(max_abs_difference(exact.y, ode.y), 1e-6);
}

TEST(StepExperiment, DiscreteModeConvergesToContinuous) {
  PidSettings pid;
  pid.gains = {90, 3, 1, 100};
  double previous = 1e9;
  for (double ts : {2e-3, 1e-3, 5e-4}) {
    auto s = settings(ts, 2.0);
    const StepResponse c = run_step_experiment(Plant(kG1), pid, s);
    s.mode = ControllerMode::discrete;
    const StepResponse d = run_step_experiment(Plant(kG1), pid, s);
    const double error = max_abs_difference(c.y, d.y);
    EXPECT_LT(error, 0.7 * previous) << "ts " << ts;  // first order: halves with ts
    previous = error;
  }
  EXPECT_LT(previous, 0.05);
}

TEST(StepExperiment, DelayedProportionalLoopMatchesMethodOfSteps) {
  // x' = -x + u(t - L), u = K (r - x): solved by hand on [0, 3L].
  const double k = 0.5, L = 0.5, r = 1.0;
  PidSettings pid;
  pid.gains = {k, 0, 0, 100};
  const auto s = settings(0.01, 3 * L);
  const StepResponse out = run_step_experiment(Plant(parse_transfer_function("exp(-0.5*s)/(s+1)")), pid, s);
  const double x0 = k * r * (1 - std::exp(-L));
  for (std::size_t i = 0; i < out.t.size(); ++i) {
    const double t = out.t[i];
    double y = 0.0;
    if (t >= 2 * L) {
      const double q = t - 2 * L;
      y = x0 * std::exp(-q) + (k * r - k * k * r) * (1 - std::exp(-q)) + k * k * r * q * std::exp(-q);
    } else if (t >= L) {
      y = k * r * (1 - std::exp(-(t - L)));
    }
    EXPECT_NEAR(out.y[i], y, 1e-6) << "t = " << t;
  }
}

TEST(StepExperiment, OpenLoopDelayIsExactAtSamples) {
  ExperimentSettings s = settings(0.01, 5.0);
  s.open_loop = true;
  const StepResponse r = run_step_experiment(Plant(parse_transfer_function("exp(-0.123*s)/(s+1)")), {}, s);
  for (std::size_t i = 0; i < r.t.size(); ++i) {
    const double expected = r.t[i] >= 0.123 ? 1 - std::exp(-(r.t[i] - 0.123)) : 0.0;
    EXPECT_NEAR(r.y[i], expected, 1e-12);
  }
}

TEST(StepExperiment, PendulumAtSmallAmplitudeMatchesLinearisation) {
  // f = -w0^2 sin(x1) - c x2 linearises to 1/(s^2 + c s + w0^2).
  PidSettings pid;
  pid.gains = {5, 2, 1, 50};
  auto s = settings(0.01, 5.0);
  s.amplitude = 1e-4;
  for (auto mode : {ControllerMode::continuous, ControllerMode::discrete}) {
    s.mode = mode;
    const Plant nonlinear(std::shared_ptr<const ContinuousPlant>(make_pendulum({2.0, 0.5, 1.0})));
    const StepResponse a = run_step_experiment(nonlinear, pid, s);
    const StepResponse b = run_step_experiment(Plant(parse_transfer_function("1/(s^2+0.5*s+2)")), pid, s);
    EXPECT_LT(max_abs_difference(a.y, b.y), 1e-4 * s.amplitude);
  }
}

TEST(StepExperiment, ActuatorSaturationBoundsTheInput) {
  PidSettings pid;
  pid.gains = {90, 3, 1, 100};
  auto s = settings(0.001, 3.0);
  s.actuator_min = -5;
  s.actuator_max = 5;
  const StepResponse r = run_step_experiment(Plant(kG1), pid, s);
  for (double u : r.u) {
    EXPECT_LE(u, 5.0);
    EXPECT_GE(u, -5.0);
  }
  EXPECT_FALSE(r.diverged);
}

// Beyond white noise (issue 20): the measured open-loop output of a plant at rest is the noise
// itself plus the drift, so the sequence's statistics can be read off.
TEST(StepExperiment, ColouredNoiseIsAStationaryAr1AndDriftIsARamp) {
  PidSettings pid;
  auto s = settings(0.01, 2000.0);  // 200,001 samples
  s.open_loop = true;
  s.amplitude = 0.0;  // at rest: y is what is added to it
  s.noise_std = 0.02;
  s.noise_time = 0.1;  // lag-1 correlation exp(-0.1) = 0.905
  const StepResponse r = run_step_experiment(Plant(kG1), pid, s);
  double sq = 0.0, lag = 0.0;
  for (std::size_t k = 0; k < r.y.size(); ++k) {
    sq += r.y[k] * r.y[k];
    if (k > 0) lag += r.y[k] * r.y[k - 1];
  }
  // 200,000 samples about 20 apart in correlation time: 10,000 independent, a 1.4 % standard
  // error of the variance; 5 % and 0.01 are more than 3 of them.
  EXPECT_NEAR(std::sqrt(sq / r.y.size()), 0.02, 0.05 * 0.02);
  EXPECT_NEAR(lag / sq, std::exp(-0.1), 0.01);
  s.noise_std = 0.0;
  s.drift = 0.003;
  const StepResponse d = run_step_experiment(Plant(kG1), pid, s);
  for (std::size_t k = 0; k < d.y.size(); k += 1000) EXPECT_NEAR(d.y[k], 0.003 * d.t[k], 1e-12);
}

// A sensor of resolution q: every sample the loop and the indicators see is a multiple of q, in
// the sampled and the continuous loops (which then leave the exact closed-loop path), and an
// open-loop step reads round(y / q) q of the same step read at full resolution.
TEST(StepExperiment, QuantisedSensorReadsMultiplesOfItsQuantum) {
  const double q = 0.004;
  PidSettings pid;
  pid.gains = {90, 30, 1, 100};
  for (const ControllerMode mode : {ControllerMode::continuous, ControllerMode::discrete}) {
    auto s = settings(0.001, 2.0);
    s.mode = mode;
    s.quantum = q;
    const StepResponse r = run_step_experiment(Plant(kG1), pid, s);
    ASSERT_FALSE(r.diverged);
    for (const double y : r.y) EXPECT_NEAR(y / q, std::nearbyint(y / q), 1e-9);
    s.quantum = 0.0;
    const StepResponse fine = run_step_experiment(Plant(kG1), pid, s);
    double worst = 0.0;  // the loop moves little for a resolution of 0.4 % of the step
    for (std::size_t k = 0; k < r.y.size(); ++k) worst = std::max(worst, std::abs(r.y[k] - fine.y[k]));
    EXPECT_LT(worst, 0.05);
    EXPECT_GT(worst, 0.0);
  }
  auto s = settings(0.001, 2.0);
  s.open_loop = true;
  const StepResponse fine = run_step_experiment(Plant(kG1), pid, s);
  s.quantum = q;
  const StepResponse coarse = run_step_experiment(Plant(kG1), pid, s);
  for (std::size_t k = 0; k < fine.y.size(); ++k)
    EXPECT_EQ(coarse.y[k], q * std::nearbyint(fine.y[k] / q));
  s.quantum = -q;
  EXPECT_THROW(run_step_experiment(Plant(kG1), pid, s), std::invalid_argument);
}

TEST(StepExperiment, NoiseIsSeededAndDisturbanceIsRejected) {
  PidSettings pid;
  pid.gains = {90, 30, 1, 100};
  auto s = settings(0.001, 6.0);
  s.noise_std = 0.01;
  s.noise_seed = 7;
  const StepResponse a = run_step_experiment(Plant(kG1), pid, s);
  const StepResponse b = run_step_experiment(Plant(kG1), pid, s);
  EXPECT_EQ(a.y, b.y);
  s.noise_seed = 8;
  EXPECT_NE(a.y, run_step_experiment(Plant(kG1), pid, s).y);

  s.noise_std = 0.0;
  s.disturbance = 0.5;
  s.disturbance_time = 2.0;
  const StepResponse d = run_step_experiment(Plant(kG1), pid, s);
  EXPECT_NEAR(d.y[2001], 1.5, 0.05);  // the disturbance shows at once...
  EXPECT_NEAR(d.y.back(), 1.0, 1e-3);  // ...and the integral removes it
}

TEST(StepExperiment, UnstableLoopStopsAsDiverged) {
  PidSettings pid;
  pid.gains = {-50, 0, 0, 100};
  const StepResponse r = run_step_experiment(Plant(kG1), pid, settings(0.01, 100.0));
  EXPECT_TRUE(r.diverged);
  EXPECT_LT(r.t.size(), 10001u);
  EXPECT_EQ(r.t.size(), r.y.size());
}

TEST(StepExperiment, StepTimeDelaysTheResponse) {
  PidSettings pid;
  pid.gains = {90, 3, 1, 100};
  auto s = settings(0.001, 3.0);
  const StepResponse a = run_step_experiment(Plant(kG1), pid, s);
  s.t0 = 0.5;
  s.duration = 3.5;
  const StepResponse b = run_step_experiment(Plant(kG1), pid, s);
  for (std::size_t i = 0; i < 500; ++i) EXPECT_EQ(b.y[i], 0.0);
  for (std::size_t i = 0; i < a.y.size(); ++i) EXPECT_NEAR(b.y[i + 500], a.y[i], 1e-10);
}

TEST(StepExperiment, RejectsInvalidSettings) {
  PidSettings pid;
  const Plant g1(kG1);
  auto bad = [&](auto change) {
    auto s = settings(0.01, 1.0);
    change(s);
    EXPECT_THROW(run_step_experiment(g1, pid, s), std::invalid_argument);
  };
  bad([](ExperimentSettings& s) { s.sample_time = 0; });
  bad([](ExperimentSettings& s) { s.sample_time = -1; });
  bad([](ExperimentSettings& s) { s.duration = 0; });
  bad([](ExperimentSettings& s) { s.duration = std::nan(""); });
  bad([](ExperimentSettings& s) { s.t0 = 0.005; });
  bad([](ExperimentSettings& s) { s.t0 = 2.0; });
  bad([](ExperimentSettings& s) { s.noise_std = -1; });
  bad([](ExperimentSettings& s) { s.noise_time = -1; });
  bad([](ExperimentSettings& s) { s.drift = std::nan(""); });
  bad([](ExperimentSettings& s) { s.actuator_min = 1, s.actuator_max = 0; });
  EXPECT_THROW(run_step_experiment(Plant(parse_transfer_function("(s+2)/(s+1)")), pid, settings(0.01, 1)),
               std::invalid_argument);
}

TEST(StepExperiment, ReusedResponseEqualsFreshOne) {
  PidSettings pid;
  pid.gains = {90, 3, 1, 100};
  StepResponse reused;
  for (auto mode : {ControllerMode::continuous, ControllerMode::discrete}) {
    for (double duration : {2.0, 0.5}) {
      auto s = settings(0.001, duration);
      s.mode = mode;
      run_step_experiment(Plant(kG1), pid, s, reused);
      const StepResponse fresh = run_step_experiment(Plant(kG1), pid, s);
      EXPECT_EQ(reused.t, fresh.t);
      EXPECT_EQ(reused.y, fresh.y);
      EXPECT_EQ(reused.u, fresh.u);
      EXPECT_EQ(reused.diverged, fresh.diverged);
    }
  }
}

// Output limits in every mode and anti-windup, at gains whose integrator slides along the
// limit (Ki = 1e5 on G1): the clamping decision inside the ODE's right-hand side once made the
// step-size control shrink the step without end (the tuner hung at 100 % CPU).
TEST(StepExperiment, OutputLimitsInEveryModeAndAntiWindupEndQuickly) {
  const Plant plant(kG1);
  for (const ControllerMode mode : {ControllerMode::continuous, ControllerMode::discrete}) {
    for (const AntiWindup aw :
         {AntiWindup::none, AntiWindup::clamping, AntiWindup::back_calculation}) {
      for (const PidGains& gains : {PidGains{10, 1e5, 0.1, 100}, PidGains{90, 3, 1, 100},
                                    PidGains{32.17, 18.6, 12.36, 11320}}) {
        SCOPED_TRACE(::testing::Message() << "mode " << static_cast<int>(mode) << " anti-windup "
                                          << static_cast<int>(aw) << " Ki " << gains.ki);
        PidSettings pid;
        pid.gains = gains;
        pid.u_min = -1000.0;
        pid.u_max = 1000.0;
        pid.anti_windup = aw;
        ExperimentSettings s = settings(5e-4, 2.0);
        s.mode = mode;
        const auto start = std::chrono::steady_clock::now();
        const StepResponse r = run_step_experiment(plant, pid, s);
        const double seconds =
            std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
        EXPECT_LT(seconds, 2.0);  // ~0.03 s each; it never ended before
        ASSERT_FALSE(r.diverged);
        ASSERT_EQ(r.t.size(), 4001u);
        for (double u : r.u) ASSERT_LE(std::abs(u), 1000.0);
        if (gains.ki == 3) {  // |u| <= 190 never reaches the limits: the unlimited loop's response
          PidSettings free = pid;
          free.u_min = -std::numeric_limits<double>::infinity();
          free.u_max = std::numeric_limits<double>::infinity();
          EXPECT_LT(max_abs_difference(r.y, run_step_experiment(plant, free, s).y), 1e-6);
        }
      }
    }
  }
}

TEST(StepExperiment, StaticGainOpenLoop) {
  ExperimentSettings s = settings(0.01, 1.0);
  s.open_loop = true;
  const StepResponse r = run_step_experiment(Plant(parse_transfer_function("2")), PidSettings{}, s);
  ASSERT_EQ(r.y.size(), 101u);
  EXPECT_EQ(r.y.back(), 2.0);
}

TEST(Batch, MatchesSequentialRunsInOrder) {
  std::vector<ExperimentJob> jobs;
  for (int i = 0; i < 12; ++i) {
    PidSettings pid;
    pid.gains = {10.0 + 5 * i, 1.0 + i, 0.5, 100};
    auto s = settings(0.001, 1.0);
    s.noise_std = 0.001;
    s.noise_seed = i;
    jobs.push_back({i % 2 ? Plant(kG1) : Plant(kG2A), pid, s});
  }
  const auto parallel = run_batch(jobs, 2);
  ASSERT_EQ(parallel.size(), jobs.size());
  for (std::size_t i = 0; i < jobs.size(); ++i)
    EXPECT_EQ(parallel[i].y, run_step_experiment(jobs[i].plant, jobs[i].pid, jobs[i].settings).y);
}

TEST(Batch, RethrowsTheFirstError) {
  EXPECT_THROW(parallel_for(100, [](std::size_t i) { if (i == 37) throw std::runtime_error("x"); }, 2),
               std::runtime_error);
  std::atomic<int> sum{0};
  parallel_for(1000, [&](std::size_t i) { sum += static_cast<int>(i); }, 2);
  EXPECT_EQ(sum.load(), 999 * 1000 / 2);
}

}  // namespace
}  // namespace uslc
