// Ms estimated from step data: a closed-form peak, S pointwise against the model, seeded random
// loops (orders 1-4, with and without delay) against the model's Ms, the digital loop against
// its exact S_d, setpoint weights, noise, and every flag and input check.

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <complex>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <iostream>
#include <limits>
#include <random>
#include <stdexcept>
#include <string>
#include <vector>

#include <Eigen/Dense>

#include "uslc/control/pid.hpp"
#include "uslc/experiment/step_experiment.hpp"
#include "uslc/metrics/evaluation.hpp"
#include "uslc/metrics/sensitivity.hpp"
#include "uslc/plant/state_space.hpp"
#include "uslc/plant/transfer_function.hpp"
#include "uslc/training/expert.hpp"
#include "uslc/tuning/case_file.hpp"

namespace {

using namespace uslc;
using Complex = std::complex<double>;
constexpr double kNan = std::numeric_limits<double>::quiet_NaN();

Complex polyval(const std::vector<double>& c, Complex s) {
  Complex v = 0.0;
  for (double x : c) v = v * s + x;
  return v;
}

Complex plant_at(const TransferFunction& g, double w) {
  const Complex s(0.0, w);
  return polyval(g.num, s) / polyval(g.den, s) * std::polar(1.0, -w * g.delay);
}

Complex pid_at(const PidGains& k, double w) {
  const Complex s(0.0, w);
  return k.kp + k.ki / s + k.kd * k.n * s / (s + k.n);
}

//! max |S| of a frequency function over [lo, hi], 400 points per decade then golden refinement.
template <class F>
double dense_peak(F s_of, double lo, double hi) {
  const int n = static_cast<int>(400 * std::log10(hi / lo)) + 1;
  double best = 0.0, at = lo;
  for (int i = 0; i <= n; ++i) {
    const double w = lo * std::pow(hi / lo, static_cast<double>(i) / n);
    const double m = std::abs(s_of(w));
    if (m > best) best = m, at = w;
  }
  double a = std::log(at) - 0.01, b = std::log(at) + 0.01;
  for (int i = 0; i < 60; ++i) {  // ternary search on the (locally unimodal) peak
    const double m1 = a + (b - a) / 3.0, m2 = b - (b - a) / 3.0;
    if (std::abs(s_of(std::exp(m1))) > std::abs(s_of(std::exp(m2))))
      b = m2;
    else
      a = m1;
  }
  return std::max(best, std::abs(s_of(std::exp(0.5 * (a + b)))));
}

double model_ms(const TransferFunction& g, const PidGains& k, double t_scale) {
  return dense_peak([&](double w) { return 1.0 / (1.0 + pid_at(k, w) * plant_at(g, w)); },
                    1e-4 / t_scale, 1e4 / t_scale);
}

//! The digital loop's exact S_d(e^{jwh}): the ZOH plant with its delay and DiscretePid's C_d.
Complex discrete_s(const DiscreteStateSpace& d, const PidGains& k, double w) {
  const double h = d.ts;
  const Complex z = std::polar(1.0, w * h), zi = 1.0 / z;
  const int n = static_cast<int>(d.phi.rows());
  const Eigen::MatrixXcd m = z * Eigen::MatrixXcd::Identity(n, n) - d.phi.cast<Complex>();
  const Eigen::VectorXcd gam = d.gamma0.cast<Complex>() + d.gamma1.cast<Complex>() * zi;
  Complex g = (d.c.cast<Complex>() * m.partialPivLu().solve(gam))(0);
  g *= std::pow(zi, d.delay_samples);
  const Complex c = k.kp + k.ki * h * zi / (1.0 - zi) + k.kd * k.n * (1.0 - zi) / (1.0 + k.n * h - zi);
  return 1.0 / (1.0 + c * g);
}

StepResponse run(const TransferFunction& g, const PidSettings& pid, double duration, int samples,
                 ControllerMode mode = ControllerMode::continuous, double noise = 0.0,
                 std::uint64_t seed = 1) {
  ExperimentSettings s;
  s.duration = duration;
  s.sample_time = duration / (samples - 1);
  s.mode = mode;
  s.noise_std = noise;
  s.noise_seed = seed;
  return run_step_experiment(Plant(g), pid, s);
}

PidSettings with_gains(double kp, double ki, double kd, double n) {
  PidSettings p;
  p.gains = {kp, ki, kd, n};
  return p;
}

// Closed form: G = K/(tau s + 1) under PI. |S|^2 = x (1 + tau^2 x) / ((a - tau x)^2 + b^2 x),
// x = w^2, a = K ki, b = 1 + K kp; its derivative vanishes at the x* below when
// gamma = 1 - (b^2 - 2 a tau) > 0.
TEST(Sensitivity, FirstOrderPiClosedFormPeak) {
  const double k = 1.0, tau = 1.0;
  for (const auto& [kp, ki] : {std::pair{1.0, 4.0}, std::pair{0.5, 2.0}, std::pair{2.0, 10.0}}) {
    const double a = k * ki, b = 1.0 + k * kp, gamma = 1.0 - (b * b - 2.0 * a * tau);
    ASSERT_GT(gamma, 0.0);
    const double x = (tau * tau * a * a + std::sqrt(std::pow(tau, 4) * std::pow(a, 4) + gamma * tau * tau * a * a)) /
                     (gamma * tau * tau);
    const double exact = std::sqrt(x * (1.0 + tau * tau * x) / ((a - tau * x) * (a - tau * x) + b * b * x));
    const StepResponse r = run(TransferFunction::from_coefficients({k}, {tau, 1.0}),
                               with_gains(kp, ki, 0.0, 100.0), 20.0, 4001);
    const SensitivityEstimate e = estimate_sensitivity_peak(r.sampled());
    ASSERT_TRUE(e.reliable) << to_string(e.issue);
    EXPECT_NEAR(e.peak, exact, 2e-3 * exact) << "kp " << kp << " ki " << ki;
    EXPECT_NEAR(e.frequency, std::sqrt(x), 0.02 * std::sqrt(x));
  }
}

// P control of a first-order plant: S = (tau s + 1)/(tau s + 1 + K kp) pointwise, |S| -> 1.
TEST(Sensitivity, FirstOrderPPointwiseAndPeakOne) {
  const TransferFunction g = TransferFunction::from_coefficients({2.0}, {0.5, 1.0});
  const StepResponse r = run(g, with_gains(1.5, 0.0, 0.0, 100.0), 10.0, 2001);
  const std::vector<double> w{0.1, 0.5, 1.0, 3.0, 10.0, 30.0, 100.0};
  std::vector<Complex> s(w.size());
  estimate_sensitivity(r.sampled(), {}, w, s);
  for (std::size_t i = 0; i < w.size(); ++i) {
    const Complex exact = 1.0 / (1.0 + 1.5 * plant_at(g, w[i]));
    EXPECT_LT(std::abs(s[i] - exact), 1e-3 * std::abs(exact)) << "w " << w[i];
  }
  const SensitivityEstimate e = estimate_sensitivity_peak(r.sampled());
  EXPECT_TRUE(e.reliable);
  EXPECT_NEAR(e.peak, 1.0, 1e-3);
}

struct RandomLoop {
  TransferFunction g;
  PidSettings pid;
  double t_scale;  // sum of lags + delay
};

RandomLoop random_loop(std::mt19937_64& rng) {
  std::uniform_int_distribution<int> order(1, 4);
  std::uniform_real_distribution<double> u01(0.0, 1.0);
  const auto log_uniform = [&](double lo, double hi) { return lo * std::pow(hi / lo, u01(rng)); };
  std::vector<double> den{1.0};
  double sum = 0.0;
  for (int i = order(rng); i > 0; --i) {
    const double tau = log_uniform(0.1, 3.0);
    sum += tau;
    std::vector<double> next(den.size() + 1, 0.0);
    for (std::size_t j = 0; j < den.size(); ++j) {
      next[j] += tau * den[j];
      next[j + 1] += den[j];
    }
    den = next;
  }
  const double delay = u01(rng) < 0.5 ? 0.0 : log_uniform(0.05, 1.0) * sum;
  const double k = log_uniform(0.5, 2.0);
  RandomLoop out{TransferFunction::from_coefficients({k}, den, delay), {}, sum + delay};
  // Gains around a lambda-style tuning, spread by factors up to 3 either way.
  const double kp = log_uniform(0.15, 1.5) / k;
  const double ti = log_uniform(0.4, 1.5) * sum;
  const double td = u01(rng) < 0.3 ? 0.0 : log_uniform(0.05, 0.3) * sum;
  out.pid = with_gains(kp, kp / ti, kp * td, 10.0 / out.t_scale);
  return out;
}

// Reliable estimates agree with the model's Ms; windows too short are flagged. Continuous time:
// exact simulation without delay, the ODE loop with one.
TEST(Sensitivity, RandomLoopsMatchTheModel) {
  std::mt19937_64 rng(20240606);
  int reliable_long = 0, reliable_short = 0, loops = 0, flagged_short = 0, extrapolated = 0,
      close = 0;
  double worst = 0.0;
  for (int i = 0; i < 40; ++i) {
    const RandomLoop l = random_loop(rng);
    const double ms = model_ms(l.g, l.pid.gains, l.t_scale);
    for (const double windows : {60.0, 3.0}) {
      const StepResponse r = run(l.g, l.pid, windows * l.t_scale, 3001);
      const SensitivityEstimate e = estimate_sensitivity_peak(r.sampled());
      if (windows > 10.0) ++loops;
      if (!e.reliable) {
        if (windows < 10.0) ++flagged_short;
        EXPECT_TRUE(std::isnan(e.peak) || e.issue == SensitivityIssue::peak_at_edge ||
                    e.issue == SensitivityIssue::noise_limited ||
                    e.issue == SensitivityIssue::not_settled);
        // On these loops (no lightly damped modes of their own) an unsettled window's
        // approximation with y held overstates Ms by at most its tail deviation; a plant's own
        // ringing mode can read as a resonance instead (docs/SENSITIVITY.md).
        if (e.issue == SensitivityIssue::not_settled && e.tail_extrapolated) {
          // Continued by its tail's modes: close to the model, and never much below it.
          ++extrapolated;
          const double rel = (e.peak - ms) / ms;
          close += std::abs(rel) < 0.005;
          EXPECT_GT(rel, -0.01) << "loop " << i << " est " << e.peak << " model " << ms;
        } else if (e.issue == SensitivityIssue::not_settled) {
          EXPECT_LE(e.peak, ms + e.tail_deviation + 0.01) << "loop " << i << " window " << windows;
        }
        continue;
      }
      (windows > 10.0 ? reliable_long : reliable_short) += 1;
      const double rel = std::abs(e.peak - ms) / ms;
      worst = std::max(worst, rel);
      EXPECT_LT(rel, 0.005) << "loop " << i << " window " << windows << " T: " << l.g.to_string()
                           << " kp " << l.pid.gains.kp << " ki " << l.pid.gains.ki << " kd "
                           << l.pid.gains.kd << " est " << e.peak << " model " << ms;
    }
  }
  std::cout << "reliable " << reliable_long << "/" << loops << " long windows, " << reliable_short
            << " short; flagged short " << flagged_short << ", " << extrapolated
            << " extrapolated, " << close << " of them within 0.5 %; worst relative error "
            << worst << "\n";
  EXPECT_GE(reliable_long, loops * 3 / 4);  // the property is not vacuous
  EXPECT_GE(flagged_short, loops / 2);
  EXPECT_GE(extrapolated, loops / 2);
  EXPECT_GE(close, extrapolated * 4 / 5);
}

// The digital loop: S_d(e^{jwh}) is exact on the samples, so the estimate matches the model's
// discrete peak to the tail's truncation only.
TEST(Sensitivity, DiscreteLoopMatchesExactDiscreteSensitivity) {
  std::mt19937_64 rng(77);
  int reliable = 0;
  double worst = 0.0;
  for (int i = 0; i < 20; ++i) {
    const RandomLoop l = random_loop(rng);
    const double duration = 60.0 * l.t_scale;
    const int samples = 1501;
    const StepResponse r = run(l.g, l.pid, duration, samples, ControllerMode::discrete);
    SensitivityOptions o;
    o.time = SensitivityTime::discrete;
    const SensitivityEstimate e = estimate_sensitivity_peak(r.sampled(), o);
    if (!e.reliable) continue;
    ++reliable;
    const DiscreteStateSpace d = discretize_zoh(to_state_space(l.g), duration / (samples - 1));
    const double exact = dense_peak([&](double w) { return discrete_s(d, l.pid.gains, w); },
                                    e.w_min, e.w_max);
    EXPECT_NEAR(e.peak, exact, 0.01 * exact) << "loop " << i << " " << l.g.to_string();
    worst = std::max(worst, std::abs(e.peak - exact) / exact);
  }
  std::cout << "discrete: reliable " << reliable << "/20; worst relative error " << worst << "\n";
  EXPECT_GE(reliable, 12);
}

TEST(Sensitivity, SetpointWeightsUseTheControllerPaths) {
  const TransferFunction g = parse_transfer_function("1/(s+1)^3");
  PidSettings pid = with_gains(1.2, 0.6, 0.5, 10.0);
  pid.setpoint_weight_p = 0.4;
  pid.setpoint_weight_d = 0.0;
  const StepResponse r = run(g, pid, 80.0, 4001);
  SensitivityOptions o;
  o.path_ratio = [&pid](double w, double h) { return feedback_over_reference_path(pid, w, h, false); };
  const SensitivityEstimate e = estimate_sensitivity_peak(r.sampled(), o);
  ASSERT_TRUE(e.reliable) << to_string(e.issue);
  const double ms = model_ms(g, pid.gains, 3.0);
  EXPECT_NEAR(e.peak, ms, 0.01 * ms);
  // Taking e/r as S here is wrong: the plain estimate misses by far more.
  const SensitivityEstimate naive = estimate_sensitivity_peak(r.sampled());
  EXPECT_GT(std::abs(naive.peak - ms), 0.05 * ms);
}

// Noise std 0.5 % of the step: the band shrinks to where noise moves |S| by 2 % rms; reliable
// estimates stay within 5 % of the noise-free one.
TEST(Sensitivity, NoiseNarrowsTheBandAndStaysWithinTolerance) {
  std::mt19937_64 rng(5);
  int reliable = 0;
  const double sigma = 0.005;
  for (int i = 0; i < 10; ++i) {
    const RandomLoop l = random_loop(rng);
    const StepResponse clean = run(l.g, l.pid, 60.0 * l.t_scale, 3001);
    const StepResponse noisy = run(l.g, l.pid, 60.0 * l.t_scale, 3001, ControllerMode::continuous,
                                   sigma, 100 + i);
    SensitivityOptions o;
    o.settle_tolerance = 0.03;  // the noise itself moves y by ~3.5 sigma over the tail
    const SensitivityEstimate a = estimate_sensitivity_peak(clean.sampled(), o);
    const SensitivityEstimate b = estimate_sensitivity_peak(noisy.sampled(), o);
    EXPECT_NEAR(b.noise, sigma, 0.2 * sigma);
    EXPECT_LT(b.w_max, a.w_max);
    if (!a.reliable || !b.reliable) continue;
    ++reliable;
    EXPECT_NEAR(b.peak, a.peak, 0.05 * a.peak) << "loop " << i;
  }
  EXPECT_GE(reliable, 4);
}

TEST(Sensitivity, FlagsDivergedSaturatedAndNotAtRest) {
  const TransferFunction g = parse_transfer_function("1/(s+1)^3");
  // Kp = 10 on (s+1)^-3 is unstable (critical gain 8).
  const StepResponse bad = run(g, with_gains(10.0, 0.0, 0.0, 100.0), 200.0, 4001);
  ASSERT_TRUE(bad.diverged);
  const SensitivityEstimate d = estimate_sensitivity_peak(bad.sampled());
  EXPECT_FALSE(d.reliable);
  EXPECT_EQ(d.issue, SensitivityIssue::diverged);
  EXPECT_TRUE(std::isnan(d.peak));
  // Growing oscillation still inside the divergence limit: not settled.
  const StepResponse growing = run(g, with_gains(8.5, 0.0, 0.0, 100.0), 60.0, 3001);
  ASSERT_FALSE(growing.diverged);
  const SensitivityEstimate g_est = estimate_sensitivity_peak(growing.sampled());
  EXPECT_EQ(g_est.issue, SensitivityIssue::not_settled);
  EXPECT_GT(g_est.peak, 10.0);  // its approximation shows the resonance
  EXPECT_TRUE(g_est.tail_growing);  // and its tail's modes include one that grows
  EXPECT_FALSE(g_est.tail_extrapolated);

  PidSettings limited = with_gains(3.0, 1.0, 0.0, 100.0);
  limited.u_max = 2.0;
  const StepResponse sat = run(g, limited, 60.0, 3001);
  SensitivityOptions o;
  o.u_max = 2.0;
  const SensitivityEstimate s = estimate_sensitivity_peak(sat.sampled(), o);
  EXPECT_EQ(s.issue, SensitivityIssue::saturated);
  EXPECT_TRUE(std::isnan(s.peak));

  const StepResponse ok = run(g, with_gains(1.0, 0.4, 0.0, 100.0), 80.0, 3001);
  std::vector<double> y(ok.y);
  for (double& v : y) v += 0.1;  // started away from rest
  SampledResponse shifted = ok.sampled();
  shifted.y = y;
  EXPECT_EQ(estimate_sensitivity_peak(shifted).issue, SensitivityIssue::not_at_rest);
  EXPECT_TRUE(estimate_sensitivity_peak(ok.sampled()).reliable);
}

// An unsettled window either creeps towards its end value (a sluggish PI loop: y - y_end keeps
// one sign) or rings about it (a lightly damped loop): the tuner trusts only the first's estimate.
TEST(Sensitivity, UnsettledTailCreepsOrRings) {
  const TransferFunction lag = parse_transfer_function("1/(s+1)");
  const StepResponse creeping = run(lag, with_gains(0.5, 0.02, 0.0, 100.0), 10.0, 1001);
  const SensitivityEstimate c = estimate_sensitivity_peak(creeping.sampled());
  EXPECT_EQ(c.issue, SensitivityIssue::not_settled);
  EXPECT_TRUE(c.tail_creeping);
  const TransferFunction resonant = parse_transfer_function("1/(s^2+0.05*s+1)");
  const StepResponse ringing = run(resonant, with_gains(0.2, 0.2, 0.0, 100.0), 60.0, 3001);
  const SensitivityEstimate r = estimate_sensitivity_peak(ringing.sampled());
  EXPECT_EQ(r.issue, SensitivityIssue::not_settled);
  EXPECT_FALSE(r.tail_creeping);
  const StepResponse settled = run(lag, with_gains(1.0, 1.0, 0.0, 100.0), 20.0, 1001);
  EXPECT_TRUE(estimate_sensitivity_peak(settled.sampled()).reliable);
}

TEST(Sensitivity, StepTimeAndNonUniformSamples) {
  // The same loop with the step at t0 = 2 s, and resampled on a jittered grid: same Ms.
  const TransferFunction g = parse_transfer_function("1/(s+1)^2");
  const PidSettings pid = with_gains(2.0, 1.0, 0.3, 20.0);
  const StepResponse r = run(g, pid, 40.0, 4001);
  const double ref = estimate_sensitivity_peak(r.sampled()).peak;
  ExperimentSettings s;
  s.duration = 42.0;
  s.sample_time = 0.01;
  s.t0 = 2.0;
  const StepResponse late = run_step_experiment(Plant(g), pid, s);
  const SensitivityEstimate e = estimate_sensitivity_peak(late.sampled());
  ASSERT_TRUE(e.reliable);
  EXPECT_NEAR(e.peak, ref, 1e-6 * ref);
  // Drop every third sample: non-uniform spacing (slow path), linear interpolation still exact
  // enough.
  std::vector<double> t, y;
  for (std::size_t k = 0; k < r.t.size(); ++k)
    if (k % 3 != 1) t.push_back(r.t[k]), y.push_back(r.y[k]);
  SampledResponse sparse;
  sparse.t = t;
  sparse.y = y;
  const SensitivityEstimate n = estimate_sensitivity_peak(sparse);
  ASSERT_TRUE(n.reliable);
  EXPECT_NEAR(n.peak, ref, 2e-3 * ref);
  const double ms = model_ms(g, pid.gains, 2.0);
  EXPECT_NEAR(ref, ms, 5e-3 * ms);
  SensitivityOptions o;
  o.time = SensitivityTime::discrete;
  EXPECT_THROW(estimate_sensitivity_peak(sparse, o), std::invalid_argument);
}

TEST(Sensitivity, EvaluateResponseComputesItOnlyWhenAsked) {
  const StepResponse r = run(parse_transfer_function("1/(s+1)^2"), with_gains(2.0, 1.0, 0.3, 20.0),
                             40.0, 2001);
  EvaluationOptions o;
  EXPECT_FALSE(evaluate_response(r.sampled(), o).sensitivity.has_value());
  o.sensitivity = SensitivityOptions{};
  const StepEvaluation e = evaluate_response(r.sampled(), o);
  ASSERT_TRUE(e.sensitivity.has_value());
  EXPECT_EQ(e.sensitivity->peak, estimate_sensitivity_peak(r.sampled()).peak);
}

// The benchmark batch (cases/ah and the paper's three) at their initial gains, or at the gains
// of the file USLC_SENSITIVITY_GAINS ("name kp ki kd n" lines, scripts/sensitivity-table):
// reliable estimates agree with the model. USLC_SENSITIVITY_TABLE=1 prints the table rows.
TEST(Sensitivity, BenchmarkBatchAgreesWithTheModel) {
  namespace fs = std::filesystem;
  std::vector<fs::path> files;
  for (const auto& e : fs::directory_iterator(fs::path(USLC_SOURCE_DIR) / "cases/ah"))
    if (e.path().extension() == ".toml") files.push_back(e.path());
  std::sort(files.begin(), files.end());
  for (const char* f : {"g1-paper.toml", "g2a.toml", "g2b.toml"})
    files.push_back(fs::path(USLC_SOURCE_DIR) / "cases" / f);
  std::map<std::string, PidGains> overrides;
  if (const char* path = std::getenv("USLC_SENSITIVITY_GAINS")) {
    std::ifstream in(path);
    std::string name;
    PidGains g;
    while (in >> name >> g.kp >> g.ki >> g.kd >> g.n) overrides[name] = g;
  }
  const bool table = std::getenv("USLC_SENSITIVITY_TABLE") != nullptr;
  int reliable = 0;
  for (const auto& f : files) {
    const TuningCase tc = load_case(f);
    const Plant plant = make_plant(tc);
    PidSettings pid = make_controller(tc);
    if (auto it = overrides.find(tc.name); it != overrides.end()) pid.gains = it->second;
    const ExperimentSettings s = make_experiment(tc);
    const StepResponse r = run_step_experiment(plant, pid, s);
    SensitivityOptions o;
    const bool discrete = s.mode == ControllerMode::discrete;
    o.time = discrete ? SensitivityTime::discrete : SensitivityTime::continuous;
    o.u_min = std::max(pid.u_min, s.actuator_min);
    o.u_max = std::min(pid.u_max, s.actuator_max);
    if (pid.setpoint_weight_p != 1.0 || pid.setpoint_weight_d != 1.0)
      o.path_ratio = [&pid, discrete](double w, double h) {
        return feedback_over_reference_path(pid, w, h, discrete);
      };
    const SensitivityEstimate e = estimate_sensitivity_peak(r.sampled(), o);
    const TransferFunction& g = *plant.transfer_function();
    const double t_scale = (s.duration - s.t0) / 15.0;
    double exact = model_ms(g, pid.gains, t_scale);
    if (discrete) {
      const DiscreteStateSpace d = discretize_zoh(to_state_space(g), s.sample_time);
      exact = dense_peak([&](double w) { return discrete_s(d, pid.gains, w); }, 1e-4 / t_scale,
                         0.999 * 3.14159265358979 / s.sample_time);
    }
    const double grid = max_sensitivity(g, pid.gains, t_scale);
    const double rel = (e.peak - exact) / exact;
    if (e.reliable) {
      ++reliable;
      EXPECT_LT(std::abs(rel), 0.02) << tc.name << " est " << e.peak << " model " << exact;
    }
    if (table) {
      std::printf("| %s | %.4g %.4g %.4g | %s | %.4g | %s | %.4g | %.4g | %s |\n", tc.name.c_str(),
                  pid.gains.kp, pid.gains.ki, pid.gains.kd, discrete ? "discrete" : "continuous",
                  e.peak, std::string(to_string(e.issue)).c_str(), exact, grid,
                  std::isnan(rel) ? "-" : (std::to_string(100.0 * rel).substr(0, 6) + " %").c_str());
    }
  }
  EXPECT_GE(reliable, static_cast<int>(files.size()) / 2);
}

void expect_error(const SampledResponse& r, const std::string& fragment,
                  const SensitivityOptions& o = {}) {
  try {
    estimate_sensitivity_peak(r, o);
    ADD_FAILURE() << "no exception, expected one mentioning '" << fragment << "'";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find(fragment), std::string::npos) << e.what();
  }
}

TEST(Sensitivity, BadInputIsNamed) {
  const std::vector<double> t{0, 1, 2, 3}, y{0, 0.5, 0.8, 0.9}, y3{0, 1, 2}, u3{1, 2, 3};
  const std::vector<double> back{0, 1, 1, 3}, empty;
  SampledResponse r;
  r.t = empty;
  r.y = empty;
  expect_error(r, "estimate_sensitivity_peak: need at least 2 samples");
  r.t = t;
  r.y = y3;
  expect_error(r, "t has 4 samples but the signal has 3");
  r.y = y;
  r.u = u3;
  expect_error(r, "u has 3 samples but t has 4");
  r.u = {};
  r.t = back;
  expect_error(r, "not strictly increasing at index 2");
  r.t = t;
  r.t0 = 5.0;
  expect_error(r, "t0");
  r.t0 = -1.0;
  expect_error(r, "before the first sample");
  r.t0 = 0.0;
  r.amplitude = 0.0;
  expect_error(r, "amplitude");
  r.amplitude = 1.0;
  SensitivityOptions o;
  o.points_per_decade = 0;
  expect_error(r, "points_per_decade", o);
  o = {};
  o.nyquist_fraction = 2.0;
  expect_error(r, "nyquist_fraction", o);
  o = {};
  o.time = SensitivityTime::discrete;
  r.t0 = 0.5;
  expect_error(r, "not on the sample grid", o);
  r.t0 = 0.0;
  std::vector<Complex> out(1);
  const std::vector<double> w{0.0};
  EXPECT_THROW(estimate_sensitivity(r, {}, w, out), std::invalid_argument);
  // Too few samples from t0 on is a flag, not an error.
  EXPECT_EQ(estimate_sensitivity_peak(r).issue, SensitivityIssue::too_short);
  (void)kNan;
}

}  // namespace

