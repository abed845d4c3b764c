// The runtime's header-only pieces compute what the library's originals compute: the streaming
// analyzer vs metrics/ (paper_indicators, standard_step_info, integral_criteria), the features
// and cost vs policy/ and tuning/, the PID vs DiscretePid, the gain limits vs safety/, the policy
// view vs Policy::predict. Randomized, seeded; tolerances stated per test.

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <random>
#include <vector>

#include "uslc/control/pid.hpp"
#include "uslc/metrics/evaluation.hpp"
#include "uslc/policy/features.hpp"
#include "uslc/policy/policy.hpp"
#include "uslc/runtime/host.hpp"
#include "uslc/tuning/runtime_learning.hpp"
#include "uslc/runtime/learning.hpp"
#include "uslc/runtime/pid.hpp"
#include "uslc/runtime/policy_view.hpp"
#include "uslc/runtime/streaming_step_analyzer.hpp"
#include "uslc/safety/gain_limits.hpp"
#include "uslc/tuning/tuner.hpp"

namespace {

using namespace uslc;
namespace rt = uslc::runtime;

//! |a - b| <= tol * max(1, |b|), with NaN == NaN and equal infinities equal.
::testing::AssertionResult near(double a, double b, double tol) {
  if (std::isnan(a) && std::isnan(b)) return ::testing::AssertionSuccess();
  if (std::isinf(a) || std::isinf(b)) {
    if (a == b) return ::testing::AssertionSuccess();
    return ::testing::AssertionFailure() << a << " vs " << b;
  }
  if (std::abs(a - b) <= tol * std::max(1.0, std::abs(b))) return ::testing::AssertionSuccess();
  return ::testing::AssertionFailure() << a << " vs " << b << " (diff " << a - b << ", tol " << tol
                                       << ")";
}

double opt(const std::optional<double>& v) {
  return v ? *v : std::numeric_limits<double>::quiet_NaN();
}

struct Response {
  std::vector<double> t, y, u;
  double amplitude = 1.0;
};

//! A random step response: an under- or overdamped second order (sometimes never reaching the
//! target, sometimes ending off it), random sign and amplitude, noise, jittered sample times.
Response random_response(std::mt19937_64& rng, int kind) {
  std::uniform_real_distribution<double> U(0.0, 1.0);
  Response r;
  r.amplitude = (U(rng) < 0.5 ? -1.0 : 1.0) * std::exp(4.0 * U(rng) - 2.0);
  const int n = 20 + static_cast<int>(U(rng) * 600);
  const double zeta = 0.05 + 1.5 * U(rng), wn = 2.0 + 40.0 * U(rng);
  const double gain = kind == 1 ? 0.5 + 0.4 * U(rng) : 1.0 + 0.02 * (U(rng) - 0.5);
  const double noise = kind == 2 ? 0.02 * U(rng) : 0.0;
  double t = 0.0;
  std::normal_distribution<double> N(0.0, 1.0);
  for (int k = 0; k < n; ++k) {
    r.t.push_back(t);
    const double wd = wn * std::sqrt(std::abs(1.0 - zeta * zeta));
    double s;
    if (zeta < 1.0)
      s = 1.0 - std::exp(-zeta * wn * t) *
                    (std::cos(wd * t) + zeta / std::sqrt(1 - zeta * zeta) * std::sin(wd * t));
    else
      s = 1.0 - std::exp(-wn * t) * (1.0 + wn * t);
    r.y.push_back(r.amplitude * (gain * s + noise * N(rng)));
    // A control input that kicks and settles (sometimes to 0: an integrating plant's u).
    r.u.push_back(r.amplitude * ((kind == 1 ? 0.0 : 2.0) + 5.0 * std::exp(-wn * t) * std::cos(wd * t)));
    t += 0.002 * (0.5 + U(rng));
  }
  if (kind == 3) r.y[r.y.size() / 2] = std::numeric_limits<double>::infinity();  // diverged sample
  if (kind == 4) r.y.assign(r.y.size(), 0.0);                                     // no response
  return r;
}

template <class Scalar>
rt::WindowIndicators<Scalar> stream(const Response& r, const rt::NoiseReading<Scalar>& noise = {}) {
  std::vector<Scalar> tb(r.t.size()), yb(r.t.size()), ub(r.t.size());
  rt::StreamingStepAnalyzer<Scalar> a;
  a.attach(tb.data(), yb.data(), static_cast<int>(tb.size()), r.u.empty() ? nullptr : ub.data());
  a.begin(static_cast<Scalar>(r.amplitude), {}, noise);
  for (std::size_t k = 0; k < r.t.size(); ++k)
    EXPECT_TRUE(r.u.empty() ? a.add(static_cast<Scalar>(r.t[k]), static_cast<Scalar>(r.y[k]))
                            : a.add(static_cast<Scalar>(r.t[k]), static_cast<Scalar>(r.y[k]),
                                    static_cast<Scalar>(r.u[k])));
  a.start_finalize();
  int calls = 0;
  while (!a.finalize_step(7)) ++calls;
  EXPECT_LE(calls, static_cast<int>(r.t.size() + noise.tail_samples) / 7 + 2);
  rt::WindowIndicators<Scalar> w;
  a.result(w);
  return w;
}

void expect_same(const Response& r, const rt::WindowIndicators<double>& w, double tol,
                 double time_tol) {
  const PaperIndicators p = paper_indicators(r.t, r.y, 0.0, r.amplitude);
  EXPECT_TRUE(near(w.paper_overshoot, p.overshoot, tol));
  EXPECT_TRUE(near(w.paper_error, p.error, tol * std::abs(r.amplitude)));
  EXPECT_TRUE(near(w.paper_rise, opt(p.rise_time), time_tol));
  EXPECT_TRUE(near(w.paper_settle95, opt(p.settling_time), time_tol));
  const StandardStepInfo s = standard_step_info(r.t, r.y, 0.0);
  EXPECT_TRUE(near(w.rise_time, s.rise_time, time_tol));
  EXPECT_TRUE(near(w.settling_time, s.settling_time, time_tol));
  EXPECT_TRUE(near(w.settling_min, s.settling_min, tol * std::abs(r.amplitude)));
  EXPECT_TRUE(near(w.settling_max, s.settling_max, tol * std::abs(r.amplitude)));
  EXPECT_TRUE(near(w.overshoot, s.overshoot, 100 * tol));
  EXPECT_TRUE(near(w.undershoot, s.undershoot, 100 * tol));
  EXPECT_TRUE(near(w.peak, s.peak, tol * std::abs(r.amplitude)));
  EXPECT_TRUE(near(w.peak_time, s.peak_time, time_tol));
  EXPECT_TRUE(near(w.steady_state, s.steady_state, tol * std::abs(r.amplitude)));
  std::vector<double> e(r.y.size());
  for (std::size_t k = 0; k < e.size(); ++k) e[k] = r.amplitude - r.y[k];
  const IntegralCriteria ic = integral_criteria(r.t, e, 0.0);
  EXPECT_TRUE(near(w.iae, ic.iae, tol * std::abs(r.amplitude)));
  if (!std::isfinite(s.steady_state)) return;  // diverged: the shape is not used
  const ResponseShape sh = response_shape(r.t, r.y, r.u, 0.0, r.amplitude);
  EXPECT_TRUE(near(w.u_final, sh.u_final, tol * std::abs(r.amplitude)));
  EXPECT_TRUE(near(w.u_variation, sh.u_variation, tol * std::abs(r.amplitude)));
  EXPECT_TRUE(near(w.y_variation, sh.y_variation, tol * std::abs(r.amplitude)));
  EXPECT_EQ(w.error_sign_changes, sh.error_sign_changes);
}

// The analyzer vs metrics/ on 2000 random responses (5 kinds). Double: agreement to 1e-12
// (relative, or absolute below 1); the operations are the same, so any larger gap is a
// difference of definition.
TEST(RuntimeAnalyzer, MatchesMetricsOnRandomResponses) {
  std::mt19937_64 rng(5);
  for (int i = 0; i < 2000; ++i) {
    const Response r = random_response(rng, i % 5);
    SCOPED_TRACE("response " + std::to_string(i));
    expect_same(r, stream<double>(r), 1e-12, 1e-12);
  }
}

// Float: the same data rounded to float, against the double metrics. Tolerances: 1e-4 relative
// on levels and 1e-4 relative (of the 1 s windows) on times, except where float rounding moves
// a sample across a level: then a time may differ by one sample interval (<= 3 ms here) and
// settling time may jump, so those are checked only on noise-free, clearly crossing responses.
TEST(RuntimeAnalyzer, FloatAgreesWithDoubleMetrics) {
  std::mt19937_64 rng(55);
  int checked = 0;
  for (int i = 0; i < 500; ++i) {
    const Response r = random_response(rng, i % 2);  // kinds 0, 1: smooth
    const rt::WindowIndicators<float> w = stream<float>(r);
    const PaperIndicators p = paper_indicators(r.t, r.y, 0.0, r.amplitude);
    EXPECT_TRUE(near(w.paper_overshoot, p.overshoot, 1e-4));
    EXPECT_TRUE(near(w.paper_error / r.amplitude, p.error / r.amplitude, 1e-4));
    EXPECT_TRUE(near(w.paper_rise, opt(p.rise_time), 3e-3));
    EXPECT_TRUE(near(w.paper_settle95, opt(p.settling_time), 3e-3));
    std::vector<double> e(r.y.size());
    for (std::size_t k = 0; k < e.size(); ++k) e[k] = r.amplitude - r.y[k];
    EXPECT_TRUE(near(w.iae / std::abs(r.amplitude),
                     integral_criteria(r.t, e, 0.0).iae / std::abs(r.amplitude), 1e-4));
    const StandardStepInfo s = standard_step_info(r.t, r.y, 0.0);
    EXPECT_TRUE(near(w.overshoot, s.overshoot, 1e-2));  // [%]
    ++checked;
  }
  EXPECT_EQ(checked, 500);
}

TEST(RuntimeAnalyzer, RefusesSamplesBeyondCapacity) {
  std::vector<double> t(3), y(3);
  rt::StreamingStepAnalyzer<double> a;
  a.attach(t.data(), y.data(), 3);
  a.begin(1.0);
  EXPECT_TRUE(a.add(0.0, 0.0));
  EXPECT_TRUE(a.add(0.1, 0.5));
  EXPECT_TRUE(a.add(0.2, 1.0));
  EXPECT_FALSE(a.add(0.3, 1.0));
  EXPECT_EQ(a.size(), 3);
}

// Features and cost vs compute_features / tuning_cost / target_met on the same responses, for
// both indicator sets and both cost scales: 1e-12.
// Under noise the window reads through a moving average and a tail mean (noise_reading): a
// second order (zeta 0.5, 10 rad/s: 16.3 % overshoot, peak at 0.363 s) sampled at 1 kHz for 2 s
// with white noise of 1 % and 3 % of the step reads close to its clean self. The tolerances are
// the reading's noise: the box's sigma (0.24 % and 0.65 % of the step; 3 of them on the peak,
// the largest of some dozens of box values) and a crossing's (box sigma over the slope, 5 /s).
// The raw samples overshoot by the largest of hundreds of noise samples: 2 to 3 sigma more.
TEST(RuntimeAnalyzer, ReadsANoisyResponseThroughTheNoise) {
  const double zeta = 0.5, w = 10.0, wd = w * std::sqrt(1 - zeta * zeta);
  Response clean;
  for (int k = 0; k < 2000; ++k) {
    const double t = 1e-3 * k;
    clean.t.push_back(t);
    clean.y.push_back(1 - std::exp(-zeta * w * t) * (std::cos(wd * t) + zeta * w / wd * std::sin(wd * t)));
  }
  const rt::WindowIndicators<double> c = stream<double>(clean);
  for (const double sigma : {0.01, 0.03}) {
    Response noisy = clean;
    std::mt19937_64 rng(7);
    std::normal_distribution<double> noise(0.0, sigma);
    for (double& y : noisy.y) y += noise(rng);
    const rt::NoiseReading<double> reading = rt::noise_reading(sigma, 1.0, 2000.0, 0.25);
    EXPECT_EQ(reading.half_width, sigma < 0.02 ? 8 : 10);  // a 17 or 21 ms box (10: 1 % of 2 s)
    EXPECT_EQ(reading.tail_samples, sigma < 0.02 ? 100 : 500);
    const rt::WindowIndicators<double> n = stream<double>(noisy, reading);
    const rt::WindowIndicators<double> raw = stream<double>(noisy);
    const double box = sigma / std::sqrt(2.0 * reading.half_width + 1);
    EXPECT_NEAR(n.paper_overshoot, c.paper_overshoot, 3 * box) << sigma;
    EXPECT_GT(raw.paper_overshoot - c.paper_overshoot, 3 * box) << sigma;
    EXPECT_NEAR(n.paper_error, c.paper_error, 3 * sigma / std::sqrt(reading.tail_samples)) << sigma;
    EXPECT_NEAR(n.overshoot, c.overshoot, 100 * 3 * box) << sigma;
    EXPECT_NEAR(n.paper_rise, c.paper_rise, 3 * box / 5.0) << sigma;
    // Standard errors: the box's over the slope where y* is crossed (y' = w / sqrt(1 - zeta^2)
    // e^(-zeta w t) sin(wd t), 2.97 /s there), and the end's and the peak's.
    const double slope = w / std::sqrt(1 - zeta * zeta) * std::exp(-zeta * w * c.paper_rise) * std::sin(wd * c.paper_rise);
    EXPECT_NEAR(n.paper_rise_std, box / slope, 0.3 * box / slope) << sigma;
    EXPECT_NEAR(n.paper_error_std, sigma / std::sqrt(reading.tail_samples), 1e-12) << sigma;
    EXPECT_NEAR(n.paper_overshoot_std, std::hypot(box, n.paper_error_std) / std::abs(1 - n.paper_error), 1e-12) << sigma;
    // In float (the Cortex-M's), the same reading to float's accuracy.
    rt::NoiseReading<float> fr{static_cast<float>(sigma), reading.half_width, reading.tail_samples, 3.0f};
    const rt::WindowIndicators<float> f = stream<float>(noisy, fr);
    EXPECT_NEAR(f.paper_overshoot, n.paper_overshoot, 1e-4) << sigma;
    EXPECT_NEAR(f.paper_rise, n.paper_rise, 1e-4) << sigma;
    EXPECT_NEAR(f.paper_rise_std, n.paper_rise_std, 0.01 * n.paper_rise_std) << sigma;
    EXPECT_NEAR(f.paper_error_std, n.paper_error_std, 1e-6) << sigma;
    EXPECT_EQ(c.paper_rise_std, 0.0);
    EXPECT_EQ(c.paper_overshoot_std, 0.0);
    EXPECT_NEAR(n.paper_settle95, c.paper_settle95, 3 * box / 5.0) << sigma;
    EXPECT_NEAR(n.rise_time, c.rise_time, 2 * 3 * box / 5.0) << sigma;  // two crossings
    EXPECT_NEAR(n.peak_time, c.peak_time, 0.03) << sigma;  // the peak is flat: 1 - cos
    // What is left of the noise in the variation: 2000 differences of box means, each of sd
    // sigma sqrt(2) / W, mean absolute value sqrt(2 / pi) of that; raw, sigma sqrt(2) each.
    const double left = 2000 * std::sqrt(2 / M_PI) * std::sqrt(2.0) * box / std::sqrt(2.0 * reading.half_width + 1);
    EXPECT_LT(n.y_variation - c.y_variation, 1.2 * left) << sigma;
    EXPECT_GT(raw.y_variation, 10 * c.y_variation) << sigma;
  }
}

//! The i-th of a run's tuner settings: either indicator set and cost scale, random targets.
TunerSettings random_tuner_settings(std::mt19937_64& rng, int i) {
  std::uniform_real_distribution<double> U(0.0, 1.0);
  TunerSettings ts;
  ts.indicators = i % 2 ? IndicatorSet::standard : IndicatorSet::paper;
  ts.cost.scale = i % 4 >= 2 ? CostScale::relative : CostScale::absolute;
  ts.cost.target = {0.01 * U(rng), 0.01, 0.02 + 0.2 * U(rng), 0.01 + 0.2 * U(rng)};
  return ts;
}

StepEvaluation evaluate(const Response& r, const TunerSettings& ts, double noise_threshold) {
  EvaluationOptions eo;
  eo.cost = ts.cost;
  eo.noise_threshold = noise_threshold;
  return evaluate_response({r.t, r.y, r.u, 0.0, r.amplitude, r.t.back(), false}, eo);
}

TEST(RuntimeLearning, FeaturesCostAndTargetMatchTheTuner) {
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> U(0.0, 1.0);
  for (int i = 0; i < 1000; ++i) {
    const Response r = random_response(rng, i % 3);
    const double window = r.t.back();
    const TunerSettings ts = random_tuner_settings(rng, i);
    // The samples as they are, as stream() reads them (the responses carry some noise, which
    // evaluate_response would denoise; the noisy reading is ReadsANoisyResponseThroughTheNoise's).
    const StepEvaluation ev = evaluate(r, ts, std::numeric_limits<double>::infinity());
    const PidGains g{std::exp(6 * U(rng) - 3), std::exp(6 * U(rng) - 3), std::exp(6 * U(rng) - 4),
                     100.0};
    FeatureContext fc{ts.cost.target, window, r.amplitude};
    std::array<double, kFeatureCount> f{};
    compute_features(ev, false, g, fc, f);

    const rt::WindowIndicators<double> w = stream<double>(r);
    const rt::Learning<double> l = rt::learning<double>(ts);
    double rf[rt::kFeatures];
    rt::features<double>(w, false, {g.kp, g.ki, g.kd, g.n}, l.cost, window, r.amplitude, rf);
    for (int k = 0; k < rt::kFeatures; ++k) EXPECT_TRUE(near(rf[k], f[k], 1e-12)) << "feature " << k;
    const auto ci = rt::cost_indicators(w, l.cost.indicators);
    EXPECT_TRUE(near(rt::cost(ci, l.cost, window, r.amplitude),
                     tuning_cost(ev, ts, window, r.amplitude), 1e-12));
    EXPECT_EQ(rt::target_met(ci, l.cost, r.amplitude), target_met(ev, ts, r.amplitude));
  }
}

// J's standard error under noise: the runtime's delta method is the tuner's, given the same
// indicators and standard errors (the offline ones of a denoised noisy response).
TEST(RuntimeLearning, CostStdMatchesTheTuner) {
  std::mt19937_64 rng(11);
  std::uniform_real_distribution<double> U(0.0, 1.0);
  int denoised = 0;
  for (int i = 0; i < 300; ++i) {
    Response r = random_response(rng, i % 3);
    std::normal_distribution<double> noise(0.0, 0.02 * std::abs(r.amplitude));
    for (double& y : r.y) y += noise(rng);
    const double window = r.t.back();
    const TunerSettings ts = random_tuner_settings(rng, i);
    const StepEvaluation ev = evaluate(r, ts, kNoiseThreshold);
    denoised += ev.denoised;
    rt::WindowIndicators<double> w = stream<double>(r);
    const double nan = std::numeric_limits<double>::quiet_NaN();
    w.paper_overshoot = ev.paper.overshoot, w.paper_error = ev.paper.error;
    w.paper_rise = ev.paper.rise_time.value_or(nan), w.paper_settle95 = ev.paper.settling_time.value_or(nan);
    w.overshoot = ev.standard.overshoot, w.rise_time = ev.standard.rise_time;
    w.settling_time = ev.standard.settling_time;
    w.paper_overshoot_std = ev.paper_std.overshoot, w.paper_error_std = ev.paper_std.error;
    w.paper_rise_std = ev.paper_std.rise_time.value_or(0.0);
    w.paper_settle95_std = ev.paper_std.settling_time.value_or(0.0);
    const rt::Learning<double> l = rt::learning<double>(ts);
    EXPECT_TRUE(near(rt::cost_std(w, l.cost.indicators, l.cost, window, r.amplitude),
                     tuning_cost_std(ev, ts, window, r.amplitude), 1e-12)) << i;
  }
  EXPECT_GT(denoised, 250);  // the comparison is of noisy responses
}

TEST(RuntimeLearning, DivergedFeaturesMatch) {
  Response r;
  r.t = {0.0, 0.01, 0.02};
  r.y = {0.0, 2.0, std::numeric_limits<double>::infinity()};
  r.u = {1.0, 2.0, 3.0};
  EvaluationOptions eo;
  const StepEvaluation ev = evaluate_response({r.t, r.y, r.u, 0.0, 1.0, 0.02, true}, eo);
  std::array<double, kFeatureCount> f{};
  compute_features(ev, true, {2, 1, 0.1, 100}, {PaperTarget{}, 0.02, 1.0}, f);
  rt::WindowIndicators<double> w = stream<double>(r);
  double rf[rt::kFeatures];
  rt::features<double>(w, true, {2, 1, 0.1, 100}, {}, 0.02, 1.0, rf);
  for (int k = 0; k < rt::kFeatures; ++k) EXPECT_TRUE(near(rf[k], f[k], 1e-12)) << "feature " << k;
}

TEST(RuntimeLearning, GainLimitsMatchSafety) {
  std::mt19937_64 rng(11);
  std::uniform_real_distribution<double> U(0.0, 1.0);
  for (int i = 0; i < 5000; ++i) {
    GainLimits gl;
    gl.min = {0.1 * U(rng), 0.1 * U(rng), 0.0, 0.0};
    gl.max = {10 + 100 * U(rng), 10 + 100 * U(rng), 1 + 10 * U(rng), 0.0};
    gl.max_change_factor = 1.1 + 5 * U(rng);
    const auto r = [&] { return U(rng) < 0.1 ? 0.0 : std::exp(10 * U(rng) - 5); };
    const PidGains cur{r(), r(), r(), 100}, prop{r(), U(rng) < 0.05 ? NAN : r(), r(), 50};
    const PidGains want = limit_gains(cur, prop, gl);
    TunerSettings ts;
    ts.limits = gl;
    const rt::Learning<double> l = rt::learning<double>(ts);
    const rt::Gains<double> got = rt::limit_gains<double>({cur.kp, cur.ki, cur.kd, cur.n},
                                                          {prop.kp, prop.ki, prop.kd, prop.n}, l.bounds);
    EXPECT_EQ(got.kp, want.kp);
    EXPECT_EQ(got.ki, want.ki);
    EXPECT_EQ(got.kd, want.kd);
    EXPECT_EQ(got.n, want.n);
    EXPECT_EQ(l.bounds.contains(got), within_bounds(want, gl));
  }
}

// Constant dt: the runtime PID and DiscretePid agree to 1e-12 (relative to max(1, |u|)), with
// limits, every anti-windup mode, setpoint weights and bumpless gain changes along the way.
TEST(RuntimePid, MatchesDiscretePid) {
  std::mt19937_64 rng(13);
  std::uniform_real_distribution<double> U(0.0, 1.0);
  for (int c = 0; c < 200; ++c) {
    PidSettings ps;
    ps.gains = {10 * U(rng), 20 * U(rng), U(rng), 10 + 500 * U(rng)};
    ps.u_min = -1 - 5 * U(rng);
    ps.u_max = 1 + 5 * U(rng);
    ps.setpoint_weight_p = U(rng);
    ps.setpoint_weight_d = U(rng);
    ps.anti_windup = static_cast<AntiWindup>(c % 3);
    const double ts = 1e-4 + 1e-2 * U(rng);
    DiscretePid ref(ps, ts);
    rt::Pid<double> pid;
    pid.configure(rt::pid_config<double>(ps));
    double y = 0.0;
    for (int k = 0; k < 300; ++k) {
      const double r = k < 150 ? 1.0 : -0.5;
      if (k == 100) {
        const PidGains g{20 * U(rng), 5 * U(rng), 0.5 * U(rng), 80.0};
        ASSERT_TRUE(ref.set_gains(g));
        ASSERT_TRUE(pid.set_gains({g.kp, g.ki, g.kd, g.n}));
      }
      const double want = ref.update(r, y);
      const double got = pid.update(r, y, ts);
      ASSERT_TRUE(near(got, want, 1e-12)) << "case " << c << " k " << k;
      EXPECT_EQ(pid.saturated(), ref.saturated());
      y += 0.05 * (got - y);
    }
  }
}

TEST(RuntimePolicy, ViewMatchesPolicyPredict) {
  const Policy policy = Policy::load(std::string(USLC_SOURCE_DIR) + "/models/uslc-policy.json");
  const rt::HostPolicy<double> hd(policy);
  const rt::HostPolicy<float> hf(policy);
  std::vector<double> wd(2 * hd.view().widest());
  std::vector<float> wf(2 * hf.view().widest());
  rt::PolicyEvaluation<double> ed;
  rt::PolicyEvaluation<float> ef;
  ed.attach(&hd.view(), wd.data());
  ef.attach(&hf.view(), wf.data());
  std::mt19937_64 rng(17);
  std::normal_distribution<double> N(0.0, 1.0);
  const auto& mean = policy.model().normalisation.input_mean;
  const auto& sd = policy.model().normalisation.input_std;
  for (int i = 0; i < 2000; ++i) {
    std::array<double, kFeatureCount> f{};
    float ff[kFeatureCount];
    for (int k = 0; k < kFeatureCount; ++k) {
      f[k] = mean[k] + 2.0 * sd[k] * N(rng);
      ff[k] = static_cast<float>(f[k]);
    }
    if (i == 0) f[3] = NAN, ff[3] = NAN;
    std::array<double, 3> want{};
    const PredictStatus st = policy.predict(f, want);
    double got[3];
    const rt::PredictResult rs = ed.predict(f.data(), got);
    EXPECT_EQ(static_cast<int>(rs), static_cast<int>(st));
    float gotf[3];
    ef.predict(ff, gotf);
    const double scale = policy.limits().max_norm;
    for (int k = 0; k < 3; ++k) {
      EXPECT_TRUE(near(got[k], want[k], 1e-12));
      EXPECT_TRUE(near(gotf[k], want[k], 1e-4 * std::max(1.0, scale)));  // float: 1e-4 of the limit
    }
  }
}

TEST(RuntimePolicy, RejectsAPolicyWithOtherFeatures) {
  PolicyModel m = Policy::load(std::string(USLC_SOURCE_DIR) + "/models/uslc-policy.json").model();
  m.feature_names[4] = "something_else";
  const Policy p(m);
  EXPECT_THROW(
      {
        try {
          rt::HostPolicy<double> h(p);
        } catch (const std::invalid_argument& e) {
          EXPECT_NE(std::string(e.what()).find("something_else"), std::string::npos);
          throw;
        }
      },
      std::invalid_argument);
}

}  // namespace
