// The identification of a low-order model from closed-loop step experiments, and the gains a
// model proposes: recovery of plants inside the model's class, a close fit outside it, the
// responses it refuses, and the proposal's consistency with the simulated experiment.

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <vector>

#include "uslc/metrics/evaluation.hpp"
#include "uslc/analysis/identification.hpp"
#include "uslc/plant/plant.hpp"
#include "uslc/training/expert.hpp"
#include "uslc/tuning/model_proposal.hpp"

namespace uslc {
namespace {

ExperimentSettings experiment(double duration, double ts, ControllerMode mode) {
  ExperimentSettings s;
  s.duration = duration;
  s.sample_time = ts;
  s.mode = mode;
  return s;
}

//! Closed-loop responses of the plant under each of the gains.
std::vector<StepResponse> responses(const TransferFunction& g, const std::vector<PidGains>& gains,
                                    const ExperimentSettings& s) {
  std::vector<StepResponse> out;
  for (const PidGains& k : gains) {
    PidSettings pid;
    pid.gains = k;
    out.push_back(run_step_experiment(Plant(g), pid, s));
  }
  return out;
}

std::vector<const StepResponse*> pointers(const std::vector<StepResponse>& r) {
  std::vector<const StepResponse*> out;
  for (const auto& x : r) out.push_back(&x);
  return out;
}

//! The fit to the plant's closed-loop responses under each of the gains (u held over each
//! sample when the experiment's PID is digital).
std::optional<IdentifiedModel> fit_of(const TransferFunction& g, const std::vector<PidGains>& gains,
                                      const ExperimentSettings& s, double time_scale) {
  const auto r = responses(g, gains, s);
  IdentificationOptions o;
  o.time_scale = time_scale;
  o.held_input = s.mode == ControllerMode::discrete;
  return identify_model(pointers(r), o);
}

//! Largest difference of the open-loop unit-step responses over the window, relative to the
//! largest |y| of the true one.
double step_difference(const TransferFunction& truth, const TransferFunction& fit, double duration,
                       double ts) {
  ExperimentSettings s = experiment(duration, ts, ControllerMode::discrete);
  s.open_loop = true;
  PidSettings pid;
  const StepResponse a = run_step_experiment(Plant(truth), pid, s);
  const StepResponse b = run_step_experiment(Plant(fit), pid, s);
  double diff = 0.0, scale = 0.0;
  for (std::size_t k = 0; k < a.y.size(); ++k) {
    diff = std::max(diff, std::abs(a.y[k] - b.y[k]));
    scale = std::max(scale, std::abs(a.y[k]));
  }
  return diff / scale;
}

TEST(Identification, RecoversAPlantOfItsClassFromDigitalLoops) {
  // 2 (1 + 0.4 s) e^{-0.3 s} / ((s^2/4 + 0.3 s + 1)(0.5 s + 1)): a resonance, a zero, a delay.
  const TransferFunction g = parse_transfer_function("2*(1+0.4*s)*exp(-0.3*s)/((0.25*s^2+0.3*s+1)*(0.5*s+1))");
  // A digital PID's u is held over each sample: the fit can be exact.
  const ExperimentSettings s = experiment(15.0, 0.01, ControllerMode::discrete);
  const auto fit = fit_of(g, {{0.1, 0.1, 0.0, 20.0}, {0.2, 0.3, 0.02, 20.0}}, s, 1.0);
  ASSERT_TRUE(fit.has_value());
  EXPECT_EQ(fit->experiments, 2);
  EXPECT_LT(fit->rms_error, 1e-4);
  EXPECT_NEAR(fit->model.dc_gain(), 2.0, 2e-3);
  EXPECT_NEAR(fit->model.delay, 0.3, 0.02);
  EXPECT_LT(step_difference(g, fit->model, 15.0, 0.01), 2e-3);
}

TEST(Identification, FitsHigherOrderAnalogLoopsClosely) {
  // Outside the class: 1/(s+1)^8 under an analog PID, u sampled (the mean of two samples acts).
  const TransferFunction g = parse_transfer_function("1/(s+1)^8");
  const ExperimentSettings s = experiment(120.0, 0.08, ControllerMode::continuous);
  const auto fit = fit_of(g, {{0.3, 0.075, 0.24, 2.5}}, s, 8.0);
  ASSERT_TRUE(fit.has_value());
  EXPECT_LT(fit->rms_error, 2e-3);
  EXPECT_NEAR(fit->model.dc_gain(), 1.0, 0.01);
  EXPECT_LT(step_difference(g, fit->model, 120.0, 0.08), 0.03);
}

TEST(Identification, ChoosesTheIntegratingStructureForAnIntegratingPlant) {
  // ah-integrating: a slow pole would only approach it, and get its low frequencies wrong.
  const TransferFunction g = parse_transfer_function("(s+6)^2/(s*(s+1)^2*(s+36))");
  const auto fit = fit_of(g, {{0.3, 0.223, 0.081, 7.42}},
                          experiment(40.4, 0.027, ControllerMode::continuous), 2.7);
  ASSERT_TRUE(fit.has_value());
  EXPECT_EQ(fit->model.den.back(), 0.0);  // a pole at the origin
  EXPECT_TRUE(std::isinf(fit->model.dc_gain()));
  EXPECT_LT(fit->rms_error, 2e-3);
  // Its velocity gain lim s G(s) = 1, as the plant's.
  const auto& num = fit->model.num;
  const auto& den = fit->model.den;
  EXPECT_NEAR(num.back() / den[den.size() - 2], 1.0, 0.02);
}

TEST(Identification, FitsThroughMeasurementNoise) {
  // Gaussian noise of 1 % of the step on every sample: the fit's error is the noise, its model
  // the plant's (the noise averages out over 1500 samples).
  const TransferFunction g = parse_transfer_function("1/(s+1)^2");
  ExperimentSettings s = experiment(30.0, 0.02, ControllerMode::continuous);
  s.noise_std = 0.01;
  s.noise_seed = 7;
  const auto fit = fit_of(g, {{0.6, 0.5, 0.1, 10.0}}, s, 2.0);
  ASSERT_TRUE(fit.has_value());
  EXPECT_NEAR(fit->rms_error, 0.01, 0.002);
  EXPECT_NEAR(fit->model.dc_gain(), 1.0, 0.02);
  EXPECT_LT(step_difference(g, fit->model, 30.0, 0.02), 0.03);
}

TEST(Identification, IsDeterministic) {
  const TransferFunction g = parse_transfer_function("(1-0.5*s)/(s+1)^3");
  const auto r = responses(g, {{0.3, 0.15, 0.12, 5.0}}, experiment(45.0, 0.03, ControllerMode::continuous));
  IdentificationOptions o;
  o.time_scale = 3.0;
  const auto a = identify_model(pointers(r), o), b = identify_model(pointers(r), o);
  ASSERT_TRUE(a && b);
  EXPECT_EQ(a->model.num, b->model.num);
  EXPECT_EQ(a->model.den, b->model.den);
  EXPECT_EQ(a->model.delay, b->model.delay);
  EXPECT_EQ(a->evaluations, b->evaluations);
}

TEST(Identification, UsesOnlyResponsesFromRest) {
  const TransferFunction g = parse_transfer_function("1/(s+1)^2");
  auto r = responses(g, {{0.3, 0.3, 0.06, 10.0}, {0.6, 0.5, 0.1, 10.0}},
                     experiment(30.0, 0.02, ControllerMode::continuous));
  IdentificationOptions o;
  o.time_scale = 2.0;
  StepResponse diverged = r[0];
  diverged.diverged = true;
  StepResponse moving = r[1];
  for (double& y : moving.y) y += 0.1;  // not at rest when the step comes
  StepResponse short_one = r[0];
  short_one.t.resize(10), short_one.y.resize(10), short_one.u.resize(10);
  EXPECT_FALSE(identify_model(std::vector<const StepResponse*>{&diverged, &moving, &short_one}, o));
  EXPECT_FALSE(identify_model(std::vector<const StepResponse*>{}, o));
  const auto fit = identify_model(std::vector<const StepResponse*>{&diverged, &r[1], &moving}, o);
  ASSERT_TRUE(fit.has_value());
  EXPECT_EQ(fit->experiments, 1);
}

TEST(Identification, RejectsInvalidOptions) {
  IdentificationOptions o;
  o.time_scale = 0.0;
  EXPECT_THROW(identify_model({}, o), std::invalid_argument);
  o = {};
  o.local_starts = 0;
  EXPECT_THROW(identify_model({}, o), std::invalid_argument);
  o = {};
  o.local_evaluations = 0;
  EXPECT_THROW(identify_model({}, o), std::invalid_argument);
}

//! The tuner's residuals of gains on the plant.
std::array<double, 4> residuals_on(const TransferFunction& g, const PidGains& k,
                                   const ExperimentSettings& s, const TunerSettings& t) {
  PidSettings pid;
  pid.gains = k;
  const StepResponse r = run_step_experiment(Plant(g), pid, s);
  EvaluationOptions eo;
  eo.cost = t.cost;
  const StepEvaluation e = evaluate_response(r.sampled(), eo);
  return tuning_residuals(e, t, r.duration - r.t0, r.amplitude);
}

//! The tuner's J of gains on the plant (the norm of its residuals).
double cost_on(const TransferFunction& g, const PidGains& k, const ExperimentSettings& s,
               const TunerSettings& t) {
  const auto r = residuals_on(g, k, s, t);
  return std::sqrt(r[0] * r[0] + r[1] * r[1] + r[2] * r[2] + r[3] * r[3]);
}

TunerSettings lags_settings() {
  TunerSettings t;
  t.cost.target = {0.02, 0.01, 3.0, 2.0};  // ah-lags-n2's targets
  t.cost.scale = CostScale::relative;
  return t;
}

TEST(ModelProposal, PredictsItsOwnCostAndKeepsTheMsLimit) {
  const TransferFunction g = parse_transfer_function("1/(s+1)^2");
  const ExperimentSettings s = experiment(30.0, 0.02, ControllerMode::continuous);
  const TunerSettings t = lags_settings();
  const PidGains centre{0.3, 0.3, 0.06, 10.0};
  PidSettings pid;
  const auto p = propose_from_model(g, pid, s, t, centre, 1.9, 2.0);
  ASSERT_TRUE(p.has_value());
  EXPECT_NEAR(p->predicted_cost, cost_on(g, p->gains, s, t), 1e-12);
  EXPECT_LE(p->predicted_ms, 1.9);
  EXPECT_NEAR(p->predicted_ms, max_sensitivity(g, p->gains, 2.0, 100), 1e-12);
  // The centre is a point of the grid: the proposal is never worse than it.
  EXPECT_LE(p->predicted_cost, cost_on(g, centre, s, t));
  EXPECT_GT(p->simulations, 729);
  EXPECT_EQ(p->gains.n, centre.n);
}

TEST(ModelProposal, CorrectsTheModelByItsErrorAtTheCentre) {
  const TransferFunction g = parse_transfer_function("1/(s+1)^2");
  const ExperimentSettings s = experiment(30.0, 0.02, ControllerMode::continuous);
  const TunerSettings t = lags_settings();
  const PidGains centre{0.8, 0.5, 0.5, 10.0};
  PidSettings pid;
  const auto at_centre = residuals_on(g, centre, s, t);
  const auto plain = propose_from_model(g, pid, s, t, centre, 1.9, 2.0);
  // Measured as the model predicts: no correction, the same search.
  const auto same = propose_from_model(g, pid, s, t, centre, 1.9, 2.0, MeasuredResiduals{centre, at_centre});
  ASSERT_TRUE(plain && same);
  EXPECT_EQ(plain->gains.kp, same->gains.kp);
  EXPECT_EQ(plain->gains.kd, same->gains.kd);
  // The plant overshoots 1 % more than the model at the centre: the proposal aims at an
  // overshoot 1 % below the target on the model, and its J is of the corrected residuals.
  auto measured = at_centre;
  const double sqrt_a = std::sqrt(t.cost.weights.a);
  measured[0] -= 0.01 * sqrt_a;  // the residual is sqrt(a) (target - overshoot)
  const auto corrected = propose_from_model(g, pid, s, t, centre, 1.9, 2.0, MeasuredResiduals{centre, measured});
  ASSERT_TRUE(corrected.has_value());
  auto r = residuals_on(g, corrected->gains, s, t);
  r[0] -= 0.01 * sqrt_a;
  EXPECT_NEAR(corrected->predicted_cost, std::hypot(std::hypot(r[0], r[1]), std::hypot(r[2], r[3])), 1e-12);
  EXPECT_NE(corrected->gains.kp, plain->gains.kp);
  // The error's deviation is not corrected (the window's last sample; docs/TUNING.md).
  auto error_only = at_centre;
  error_only[1] += 0.005;
  const auto uncorrected = propose_from_model(g, pid, s, t, centre, 1.9, 2.0, MeasuredResiduals{centre, error_only});
  ASSERT_TRUE(uncorrected.has_value());
  EXPECT_EQ(uncorrected->gains.kp, plain->gains.kp);
}

TEST(ModelProposal, KeepsAZeroGainAtZero) {
  const TransferFunction g = parse_transfer_function("1/(s+1)^2");
  const ExperimentSettings s = experiment(30.0, 0.02, ControllerMode::continuous);
  PidSettings pid;
  const auto p = propose_from_model(g, pid, s, lags_settings(), {0.3, 0.3, 0.0, 10.0}, 1.9, 2.0);
  ASSERT_TRUE(p.has_value());
  EXPECT_EQ(p->gains.kd, 0.0);
  EXPECT_GT(p->gains.kp, 0.0);
}

TEST(ModelProposal, NoneWhenTheLimitCannotBeMet) {
  // Ms >= 1 for every loop: a limit of 1 leaves no robust point.
  const TransferFunction g = parse_transfer_function("1/(s+1)^2");
  const ExperimentSettings s = experiment(30.0, 0.02, ControllerMode::continuous);
  PidSettings pid;
  EXPECT_FALSE(propose_from_model(g, pid, s, lags_settings(), {0.3, 0.3, 0.06, 10.0}, 1.0, 2.0));
}

}  // namespace
}  // namespace uslc
