//! Tests of policy/trainer: backpropagation against finite differences, learning a known smooth
//! function, early stopping with the best weights kept, determinism from the seed, Huber's
//! robustness to label outliers, float inference of a trained network.

#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <cmath>
#include <limits>
#include <random>
#include <stdexcept>
#include <string>
#include <vector>

#include "uslc/policy/mlp.hpp"
#include "uslc/policy/policy.hpp"
#include "uslc/policy/trainer.hpp"

namespace {

using uslc::Mlp;
using uslc::TrainerOptions;
using uslc::TrainingLoss;

//! Rows of (x in U[-2, 2]^3, y = sin(x0) + x1 x2), a fraction `outliers` of labels shifted by
//! U[-20, 20].
void smooth_function(int rows, std::uint64_t seed, double outliers, Eigen::MatrixXd& x,
                     Eigen::MatrixXd& y) {
  std::mt19937_64 e(seed);
  std::uniform_real_distribution<double> u(-2.0, 2.0);
  std::bernoulli_distribution outlier(outliers);
  x.resize(rows, 3);
  y.resize(rows, 1);
  for (int i = 0; i < rows; ++i) {
    for (int j = 0; j < 3; ++j) x(i, j) = u(e);
    y(i, 0) = std::sin(x(i, 0)) + x(i, 1) * x(i, 2);
    if (outlier(e)) y(i, 0) += 10.0 * u(e);
  }
}

double mse(const Eigen::MatrixXd& a, const Eigen::MatrixXd& b) {
  return (a - b).squaredNorm() / static_cast<double>(a.size());
}

TrainerOptions small_options() {
  TrainerOptions o;
  o.hidden_layers = {32, 32};
  o.max_epochs = 200;
  o.patience = 20;
  o.seed = 3;
  o.limit_quantile = 1.0;  // the test measures the network, not the protection
  return o;
}

// ---------------------------------------------------------------------------------------------
// Gradient

double gradient_check(TrainingLoss loss, double huber_delta) {
  Mlp net = Mlp::glorot_uniform({3, 5, 4, 2}, 17);
  std::mt19937_64 e(5);
  std::normal_distribution<double> n(0.0, 1.0);
  for (Eigen::Index i = 0; i < net.parameter_count(); ++i) net.mutable_parameters()[i] += 0.3 * n(e);
  Eigen::MatrixXd x(9, 3), y(9, 2);
  for (Eigen::Index i = 0; i < x.size(); ++i) x.data()[i] = n(e);
  for (Eigen::Index i = 0; i < y.size(); ++i) y.data()[i] = 2.0 * n(e);
  Eigen::VectorXd analytic;
  uslc::loss_and_gradient(net, x, y, loss, huber_delta, analytic);
  Eigen::VectorXd numeric(net.parameter_count());
  const double h = 1e-6;
  Eigen::VectorXd ignored;
  for (Eigen::Index i = 0; i < net.parameter_count(); ++i) {
    const double keep = net.parameters()[i];
    net.mutable_parameters()[i] = keep + h;
    const double up = uslc::loss_and_gradient(net, x, y, loss, huber_delta, ignored);
    net.mutable_parameters()[i] = keep - h;
    const double down = uslc::loss_and_gradient(net, x, y, loss, huber_delta, ignored);
    net.mutable_parameters()[i] = keep;
    numeric[i] = (up - down) / (2.0 * h);
  }
  return (analytic - numeric).norm() / numeric.norm();
}

// Measured: 1.3e-9 (MSE) and 2.0e-9 (Huber).
TEST(TrainerGradient, BackpropagationMatchesFiniteDifferencesForMse) {
  EXPECT_LT(gradient_check(TrainingLoss::mse, 1.0), 1e-6);
}

TEST(TrainerGradient, BackpropagationMatchesFiniteDifferencesForHuber) {
  // delta = 0.5 with residuals of size ~2: most entries are in the linear part.
  EXPECT_LT(gradient_check(TrainingLoss::huber, 0.5), 1e-6);
}

TEST(TrainerGradient, LossValuesByDefinition) {
  Mlp net({1, 1});  // zero weights: predicts 0
  Eigen::MatrixXd x = Eigen::MatrixXd::Zero(2, 1), y(2, 1);
  y << 0.5, -3.0;
  Eigen::VectorXd g;
  EXPECT_DOUBLE_EQ(uslc::loss_and_gradient(net, x, y, TrainingLoss::mse, 1.0, g),
                   (0.25 + 9.0) / 2.0);
  // Huber (delta 1): 0.5^2 inside; 1 (2*3 - 1) = 5 outside.
  EXPECT_DOUBLE_EQ(uslc::loss_and_gradient(net, x, y, TrainingLoss::huber, 1.0, g),
                   (0.25 + 5.0) / 2.0);
  EXPECT_THROW(uslc::loss_and_gradient(net, Eigen::MatrixXd::Zero(2, 2), y, TrainingLoss::mse,
                                       1.0, g),
               std::invalid_argument);
}

// ---------------------------------------------------------------------------------------------
// Learning

TEST(Trainer, LearnsASmoothFunction) {
  Eigen::MatrixXd x, y, x_test, y_test;
  smooth_function(4000, 7, 0.0, x, y);
  smooth_function(2000, 8, 0.0, x_test, y_test);
  const auto r = uslc::train_policy(x, y, small_options());
  const double variance = (y_test.array() - y_test.mean()).square().mean();  // about 2.4
  const double test_mse = mse(uslc::predict_rows(r.model, x_test, false), y_test);
  // Measured: validation MSE 4.7e-5 (normalised), test MSE 9.1e-5; 177 epochs, best 157.
  EXPECT_LT(r.best_validation_mse, 5e-4);
  EXPECT_LT(test_mse, 1e-3);
  EXPECT_LT(test_mse, 1e-3 * variance);
  EXPECT_EQ(r.train_rows, 3200);
  EXPECT_EQ(r.validation_rows, 800);
  EXPECT_GT(r.wall_time, 0.0);
  // The loss curve falls by orders of magnitude.
  EXPECT_LT(r.curve.back().train_loss, 0.01 * r.curve.front().train_loss);
}

TEST(Trainer, EarlyStoppingStopsOnNoiseAndKeepsTheBestEpoch) {
  // Labels independent of the inputs: nothing generalises, validation loss rises soon.
  std::mt19937_64 e(1);
  std::normal_distribution<double> n(0.0, 1.0);
  Eigen::MatrixXd x(600, 4), y(600, 2);
  for (Eigen::Index i = 0; i < x.size(); ++i) x.data()[i] = n(e);
  for (Eigen::Index i = 0; i < y.size(); ++i) y.data()[i] = n(e);
  TrainerOptions o = small_options();
  o.hidden_layers = {64, 64};
  o.max_epochs = 500;
  o.patience = 10;
  std::vector<uslc::EpochProgress> seen;
  o.on_epoch = [&](const uslc::EpochProgress& p) { seen.push_back(p); };
  const auto r = uslc::train_policy(x, y, o);
  EXPECT_TRUE(r.stopped_early);
  EXPECT_LT(static_cast<int>(r.curve.size()), 500);
  EXPECT_EQ(static_cast<int>(r.curve.size()), r.best_epoch + o.patience);
  // The kept epoch is the best one of the curve.
  double best = std::numeric_limits<double>::infinity();
  int arg = 0;
  for (const auto& p : r.curve) {
    if (p.validation_loss < best) {
      best = p.validation_loss;
      arg = p.epoch;
    }
  }
  EXPECT_EQ(r.best_epoch, arg);
  EXPECT_EQ(r.best_validation_loss, best);
  // The callback saw every epoch in order.
  ASSERT_EQ(seen.size(), r.curve.size());
  for (std::size_t i = 0; i < seen.size(); ++i) {
    EXPECT_EQ(seen[i].epoch, static_cast<int>(i) + 1);
    EXPECT_EQ(seen[i].validation_loss, r.curve[i].validation_loss);
    EXPECT_TRUE(std::isfinite(seen[i].train_loss));
  }
  EXPECT_EQ(r.model.training["best_epoch"], r.best_epoch);
  EXPECT_EQ(r.model.training["stopped_early"], true);
}

TEST(Trainer, SameSeedSameWeightsOtherSeedOtherWeights) {
  Eigen::MatrixXd x, y;
  smooth_function(500, 2, 0.0, x, y);
  TrainerOptions o = small_options();
  o.max_epochs = 15;
  const auto a = uslc::train_policy(x, y, o);
  const auto b = uslc::train_policy(x, y, o);
  EXPECT_EQ(a.model.network.parameters(), b.model.network.parameters());  // bit-identical
  ASSERT_EQ(a.curve.size(), b.curve.size());
  for (std::size_t i = 0; i < a.curve.size(); ++i) {
    EXPECT_EQ(a.curve[i].train_loss, b.curve[i].train_loss);
    EXPECT_EQ(a.curve[i].validation_loss, b.curve[i].validation_loss);
  }
  EXPECT_EQ(a.model.normalisation.input_mean, b.model.normalisation.input_mean);
  o.seed = 4;
  const auto c = uslc::train_policy(x, y, o);
  EXPECT_NE(a.model.network.parameters(), c.model.network.parameters());
}

TEST(Trainer, HuberResistsLabelOutliers) {
  // 2 % of labels shifted by up to +-20 (the function's std is 1.5): measured test MSE on clean
  // data 0.035 with MSE, 0.0021 with Huber (delta 1 normalised).
  Eigen::MatrixXd x, y, x_test, y_test;
  smooth_function(4000, 7, 0.02, x, y);
  smooth_function(2000, 8, 0.0, x_test, y_test);
  TrainerOptions o = small_options();
  o.loss = TrainingLoss::mse;
  const double with_mse = mse(uslc::predict_rows(uslc::train_policy(x, y, o).model, x_test, false), y_test);
  o.loss = TrainingLoss::huber;
  const double with_huber =
      mse(uslc::predict_rows(uslc::train_policy(x, y, o).model, x_test, false), y_test);
  EXPECT_LT(with_huber, 0.01);
  EXPECT_LT(with_huber, 0.25 * with_mse);
}

TEST(Trainer, WithoutValidationWatchesTheTrainLoss) {
  Eigen::MatrixXd x, y;
  smooth_function(300, 2, 0.0, x, y);
  TrainerOptions o = small_options();
  o.validation_fraction = 0.0;
  o.max_epochs = 10;
  const auto r = uslc::train_policy(x, y, o);
  EXPECT_EQ(r.validation_rows, 0);
  EXPECT_EQ(r.train_rows, 300);
  EXPECT_TRUE(std::isnan(r.curve.front().validation_loss));
  EXPECT_TRUE(std::isnan(r.best_validation_mse));
  EXPECT_EQ(r.best_validation_loss, r.curve[static_cast<std::size_t>(r.best_epoch) - 1].train_loss);
}

TEST(Trainer, ModelCarriesNamesLimitsAndMetadata) {
  // kFeatureCount -> 3 like the shipped policy: default names are the features' and the label space's.
  std::mt19937_64 e(3);
  std::normal_distribution<double> n(0.0, 1.0);
  Eigen::MatrixXd x(400, uslc::kFeatureCount), y(400, 3);
  for (Eigen::Index i = 0; i < x.size(); ++i) x.data()[i] = n(e);
  for (Eigen::Index i = 0; i < y.rows(); ++i) {
    y(i, 0) = 0.5 * x(i, 0);
    y(i, 1) = std::tanh(x(i, 1) * x(i, 2));
    y(i, 2) = -0.2 * x(i, 3);
  }
  TrainerOptions o;
  o.hidden_layers = {16};
  o.max_epochs = 5;
  o.metadata = {{"plant_families", {"second_order", "fopdt"}}, {"seed", "overwritten"}};
  const auto r = uslc::train_policy(x, y, o);
  const auto& m = r.model;
  EXPECT_EQ(m.network.layer_sizes(), (std::vector<int>{uslc::kFeatureCount, 16, 3}));
  EXPECT_EQ(m.feature_names.front(), "paper_overshoot");
  EXPECT_EQ(m.output_names, (std::vector<std::string>{"d_log_kp", "d_log_ki", "d_log_kd"}));
  EXPECT_EQ(m.training["plant_families"][1], "fopdt");
  EXPECT_EQ(m.training["seed"], 1);  // the trainer's own keys win
  EXPECT_EQ(m.training["rows"], 400);
  EXPECT_EQ(m.training["loss"], "huber");
  EXPECT_EQ(m.training["loss_curve"]["train"].size(), r.curve.size());
  // Limits: 99th percentile of |label| on the training rows, so below the largest |label|.
  for (int k = 0; k < 3; ++k) {
    EXPECT_GT(m.limits.max_abs[k], 0.0);
    EXPECT_LE(m.limits.max_abs[k], y.col(k).cwiseAbs().maxCoeff());
  }
  EXPECT_GT(m.limits.max_norm, m.limits.max_abs.maxCoeff() * 0.5);
  // The model is deployable as a Policy and predict agrees with predict_rows.
  const uslc::Policy policy(m);
  const Eigen::MatrixXd rows = uslc::predict_rows(m, x.topRows(50));
  for (int i = 0; i < 50; ++i) {
    std::array<double, uslc::kFeatureCount> f;
    for (int j = 0; j < uslc::kFeatureCount; ++j) f[static_cast<std::size_t>(j)] = x(i, j);
    std::array<double, 3> d;
    policy.predict(f, d);
    for (int k = 0; k < 3; ++k) EXPECT_NEAR(d[static_cast<std::size_t>(k)], rows(i, k), 1e-12);
  }
  // paper_delta names.
  o.label_space = uslc::LabelSpace::paper_delta;
  EXPECT_EQ(uslc::train_policy(x, y, o).model.output_names,
            (std::vector<std::string>{"d_kp", "d_ki", "d_kd"}));
}

TEST(Trainer, TrainedWeightsAreRoundedToNineDigits) {
  Eigen::MatrixXd x, y;
  smooth_function(200, 2, 0.0, x, y);
  TrainerOptions o = small_options();
  o.max_epochs = 3;
  const auto r = uslc::train_policy(x, y, o);
  for (Eigen::Index i = 0; i < r.model.network.parameter_count(); ++i) {
    const double v = r.model.network.parameters()[i];
    char text[32];
    std::snprintf(text, sizeof text, "%.9g", v);
    EXPECT_EQ(std::strtod(text, nullptr), v);
  }
}

TEST(Trainer, FloatInferenceOfATrainedNetworkMatchesDouble) {
  Eigen::MatrixXd x, y;
  smooth_function(2000, 7, 0.0, x, y);
  TrainerOptions o = small_options();
  o.hidden_layers = {64, 64};
  o.max_epochs = 40;
  const auto r = uslc::train_policy(x, y, o);
  const uslc::MlpInference<float> f(r.model.network);
  const auto& n = r.model.normalisation;
  double worst = 0.0;
  for (int i = 0; i < 500; ++i) {
    std::array<double, 3> z;
    std::array<float, 3> zf;
    for (int j = 0; j < 3; ++j) {
      z[static_cast<std::size_t>(j)] = (x(i, j) - n.input_mean[j]) / n.input_std[j];
      zf[static_cast<std::size_t>(j)] = static_cast<float>(z[static_cast<std::size_t>(j)]);
    }
    std::array<double, 1> out;
    std::array<float, 1> out_f;
    r.model.network.forward(z, out);
    f.forward(zf, out_f);
    // Relative, with the output's scale (1 normalised unit) as the floor near zero crossings.
    worst = std::max(worst, std::abs(out_f[0] - out[0]) / std::max(std::abs(out[0]), 1.0));
  }
  EXPECT_LT(worst, 1e-5);
}

// ---------------------------------------------------------------------------------------------
// Input checks

TEST(Trainer, RejectsBadOptionsAndData) {
  Eigen::MatrixXd x, y;
  smooth_function(50, 2, 0.0, x, y);
  const auto message = [&](const TrainerOptions& o, const Eigen::MatrixXd& xx,
                           const Eigen::MatrixXd& yy) -> std::string {
    try {
      uslc::train_policy(xx, yy, o);
    } catch (const std::invalid_argument& e) {
      return e.what();
    }
    return "";
  };
  TrainerOptions o = small_options();
  o.max_epochs = 1;
  auto bad = o;
  bad.learning_rate = 0.0;
  EXPECT_NE(message(bad, x, y).find("learning_rate"), std::string::npos);
  bad = o;
  bad.validation_fraction = 1.0;
  EXPECT_NE(message(bad, x, y).find("validation_fraction"), std::string::npos);
  bad = o;
  bad.hidden_layers = {8, 0};
  EXPECT_NE(message(bad, x, y).find("hidden_layers[1]"), std::string::npos);
  bad = o;
  bad.beta2 = 1.0;
  EXPECT_NE(message(bad, x, y).find("beta2"), std::string::npos);
  bad = o;
  bad.metadata = nlohmann::json::array();
  EXPECT_NE(message(bad, x, y).find("metadata"), std::string::npos);
  bad = o;
  bad.feature_names = {"a", "b"};
  EXPECT_NE(message(bad, x, y).find("names"), std::string::npos);
  Eigen::MatrixXd x_nan = x;
  x_nan(7, 2) = std::numeric_limits<double>::quiet_NaN();
  EXPECT_NE(message(o, x_nan, y).find("x(7, 2)"), std::string::npos);
  EXPECT_NE(message(o, x.topRows(1), y.topRows(1)).find(">= 2 rows"), std::string::npos);
  EXPECT_NE(message(o, x, y.topRows(10)).find(">= 2 rows"), std::string::npos);
}

TEST(Trainer, RefusesConstantDataAndHugeNetworks) {
  Eigen::MatrixXd x, y;
  smooth_function(50, 2, 0.0, x, y);
  TrainerOptions o = small_options();
  o.max_epochs = 1;
  const auto message = [&](const TrainerOptions& opt, const Eigen::MatrixXd& xx,
                           const Eigen::MatrixXd& yy) -> std::string {
    try {
      uslc::train_policy(xx, yy, opt);
    } catch (const std::invalid_argument& e) {
      return e.what();
    }
    return "";
  };
  // Every row alike, or labels that never change: nothing to learn.
  const Eigen::MatrixXd same_x = Eigen::MatrixXd::Constant(x.rows(), x.cols(), 0.3);
  EXPECT_NE(message(o, same_x, y).find("every row of x is the same"), std::string::npos);
  const Eigen::MatrixXd same_y = Eigen::MatrixXd::Constant(y.rows(), y.cols(), -1.0);
  EXPECT_NE(message(o, x, same_y).find("every label row is the same"), std::string::npos);
  // One constant column among others is fine.
  Eigen::MatrixXd one_constant = x;
  one_constant.col(0).setConstant(2.0);
  EXPECT_EQ(message(o, one_constant, y), "");
  // A network too large to hold is refused up front with the size asked for.
  TrainerOptions huge = o;
  huge.hidden_layers = {65536, 65536};
  EXPECT_NE(message(huge, x, y).find("parameters, more than 16000000"), std::string::npos);
  huge.hidden_layers = {65536};  // 65536 * 21 parameters: allowed
  EXPECT_NO_THROW(huge.validate());
}

}  // namespace
