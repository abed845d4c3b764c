//! Tests of policy/policy: the deployed chain (normalise, forward, de-normalise, limit), the
//! limiting protection, file round trip with bit-identical predictions, refusal of bad files,
//! allocation-free and noexcept queries.

#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <limits>
#include <random>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

#include "support/alloc_counter.hpp"  // the one translation unit of test_policy that includes it
#include "uslc/policy/policy.hpp"

namespace {

namespace fs = std::filesystem;
using uslc::kFeatureCount;
using uslc::Policy;
using uslc::PolicyModel;
using uslc::PredictStatus;
using Features = std::array<double, kFeatureCount>;
using Delta = std::array<double, 3>;

constexpr double inf = std::numeric_limits<double>::infinity();
constexpr double nan = std::numeric_limits<double>::quiet_NaN();

PolicyModel make_model(std::uint64_t seed = 1, std::vector<int> sizes = {kFeatureCount, 64, 64, 3}) {
  PolicyModel m;
  m.network = uslc::Mlp::glorot_uniform(sizes, seed);
  std::mt19937_64 e(seed);
  std::normal_distribution<double> n(0.0, 1.0);
  for (int l = 0; l < m.network.layer_count(); ++l) {
    for (Eigen::Index i = 0; i < m.network.bias(l).size(); ++i) m.network.bias(l)[i] = 0.1 * n(e);
  }
  for (const auto name : uslc::feature_names()) m.feature_names.emplace_back(name);
  m.feature_names.resize(static_cast<std::size_t>(sizes.front()), "extra");
  for (int k = 0; k < sizes.back(); ++k) m.output_names.push_back(std::string(1, 'd').append(std::to_string(k)));
  const int n_in = sizes.front(), n_out = sizes.back();
  m.normalisation.input_mean = Eigen::VectorXd::NullaryExpr(n_in, [&] { return n(e); });
  m.normalisation.input_std = Eigen::VectorXd::NullaryExpr(n_in, [&] { return 0.5 + std::abs(n(e)); });
  m.normalisation.output_mean = Eigen::VectorXd::NullaryExpr(n_out, [&] { return 0.1 * n(e); });
  m.normalisation.output_std = Eigen::VectorXd::NullaryExpr(n_out, [&] { return 0.3 + std::abs(n(e)); });
  m.limits.max_abs = Eigen::VectorXd::Constant(n_out, 100.0);  // wide: the raw network shows
  m.limits.max_norm = 100.0;
  m.training = {{"seed", seed}, {"best_validation_loss", 0.0125}};
  return m;
}

Features random_features(std::mt19937_64& e) {
  std::normal_distribution<double> n(0.0, 2.0);
  Features f;
  for (double& v : f) v = n(e);
  return f;
}

fs::path scratch(const std::string& name) {
  const fs::path dir = fs::path(USLC_BINARY_DIR) / "test_policy";
  fs::create_directories(dir);
  return dir / name;
}

// ---------------------------------------------------------------------------------------------
// limit_output

TEST(PolicyLimitOutput, ClampsEachComponent) {
  std::array<double, 3> d{2.0, -5.0, 0.1};
  const std::array<double, 3> max_abs{1.0, 3.0, 1.0};
  EXPECT_TRUE(uslc::limit_output(d, max_abs, 100.0));
  EXPECT_EQ(d, (std::array<double, 3>{1.0, -3.0, 0.1}));
  std::array<double, 3> inside{0.5, -0.5, 0.5};
  EXPECT_FALSE(uslc::limit_output(inside, max_abs, 100.0));
  EXPECT_EQ(inside, (std::array<double, 3>{0.5, -0.5, 0.5}));
}

TEST(PolicyLimitOutput, ScalesToTheNormKeepingTheDirection) {
  std::array<double, 3> d{3.0, 4.0, 0.0};  // norm 5
  const std::array<double, 3> max_abs{10.0, 10.0, 10.0};
  EXPECT_TRUE(uslc::limit_output(d, max_abs, 1.0));
  EXPECT_NEAR(d[0], 0.6, 1e-15);
  EXPECT_NEAR(d[1], 0.8, 1e-15);
  EXPECT_EQ(d[2], 0.0);
  EXPECT_NEAR(std::hypot(d[0], d[1]), 1.0, 1e-15);
}

TEST(PolicyLimitOutput, ClampsThenScales) {
  std::array<double, 3> d{10.0, 1.0, -1.0};
  const std::array<double, 3> max_abs{1.0, 1.0, 1.0};
  EXPECT_TRUE(uslc::limit_output(d, max_abs, 1.0));
  const double s = 1.0 / std::sqrt(3.0);
  EXPECT_NEAR(d[0], s, 1e-15);
  EXPECT_NEAR(d[1], s, 1e-15);
  EXPECT_NEAR(d[2], -s, 1e-15);
}

TEST(PolicyLimitOutput, NonFiniteAndDegenerateCases) {
  const std::array<double, 3> max_abs{1.0, 2.0, 3.0};
  std::array<double, 3> d{nan, inf, -inf};
  EXPECT_TRUE(uslc::limit_output(d, max_abs, 100.0));
  EXPECT_EQ(d, (std::array<double, 3>{0.0, 2.0, -3.0}));
  std::array<double, 3> zero_norm{0.5, 0.5, 0.5};
  EXPECT_TRUE(uslc::limit_output(zero_norm, max_abs, 0.0));
  EXPECT_EQ(zero_norm, (std::array<double, 3>{0.0, 0.0, 0.0}));
  std::array<double, 3> zeros{0.0, 0.0, 0.0};
  EXPECT_FALSE(uslc::limit_output(zeros, max_abs, 0.0));
  std::array<double, 2> two{0.5, 0.5};
  EXPECT_TRUE(uslc::limit_output(two, max_abs, 10.0));  // size mismatch: zeroed
  EXPECT_EQ(two, (std::array<double, 2>{0.0, 0.0}));
}

TEST(PolicyLimitOutput, RandomPropertyBoundsHold) {
  std::mt19937_64 e(12);
  std::normal_distribution<double> n(0.0, 3.0);
  std::uniform_real_distribution<double> u(0.0, 2.0);
  for (int trial = 0; trial < 10000; ++trial) {
    std::array<double, 3> d{n(e), n(e), n(e)};
    const std::array<double, 3> before = d;
    const std::array<double, 3> max_abs{u(e), u(e), u(e)};
    const double max_norm = u(e);
    uslc::limit_output(d, max_abs, max_norm);
    double norm2 = 0.0;
    for (int k = 0; k < 3; ++k) {
      EXPECT_LE(std::abs(d[k]), max_abs[k] * (1 + 1e-15));
      // Never flips a sign, never grows a component.
      EXPECT_GE(d[k] * before[k], 0.0);
      EXPECT_LE(std::abs(d[k]), std::abs(before[k]));
      norm2 += d[k] * d[k];
    }
    EXPECT_LE(std::sqrt(norm2), max_norm * (1 + 1e-14));
  }
}

// ---------------------------------------------------------------------------------------------
// Policy

TEST(Policy, RequiresOneInputPerFeatureAndThreeOutputs) {
  EXPECT_NO_THROW(Policy{make_model()});
  EXPECT_THROW(Policy{make_model(1, {kFeatureCount, 8, 2})}, std::invalid_argument);
  EXPECT_THROW(Policy{make_model(1, {11, 8, 3})}, std::invalid_argument);
  PolicyModel bad = make_model();
  bad.normalisation.output_std[0] = 0.0;
  EXPECT_THROW(Policy{bad}, std::invalid_argument);
}

TEST(Policy, PredictIsTheDocumentedChain) {
  const PolicyModel m = make_model(4);
  const Policy policy(m);
  std::mt19937_64 e(1);
  for (int trial = 0; trial < 200; ++trial) {
    const Features f = random_features(e);
    // Reference: normalise, network, de-normalise, (wide limits never bind here).
    std::array<double, kFeatureCount> z;
    for (int i = 0; i < kFeatureCount; ++i) {
      z[static_cast<std::size_t>(i)] =
          (f[static_cast<std::size_t>(i)] - m.normalisation.input_mean[i]) / m.normalisation.input_std[i];
    }
    Delta raw, d;
    m.network.forward(z, raw);
    EXPECT_EQ(policy.predict(f, d), PredictStatus::ok);
    for (int k = 0; k < 3; ++k) {
      EXPECT_EQ(d[static_cast<std::size_t>(k)],
                m.normalisation.output_mean[k] + m.normalisation.output_std[k] * raw[static_cast<std::size_t>(k)]);
    }
  }
}

TEST(Policy, LimitsAreAppliedAndReported) {
  PolicyModel m = make_model(4);
  m.limits.max_abs = Eigen::Vector3d(0.01, 0.01, 0.01);
  m.limits.max_norm = 0.01;
  const Policy policy(m);
  std::mt19937_64 e(2);
  for (int trial = 0; trial < 100; ++trial) {
    const Features f = random_features(e);
    Delta d, unlimited;
    EXPECT_EQ(policy.predict_unlimited(f, unlimited), PredictStatus::ok);
    EXPECT_EQ(policy.predict(f, d), PredictStatus::limited);
    Delta expected = unlimited;
    uslc::limit_output(expected, std::array<double, 3>{0.01, 0.01, 0.01}, 0.01);
    EXPECT_EQ(d, expected);
    EXPECT_LE(std::sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]), 0.01 * (1 + 1e-15));
  }
}

TEST(Policy, NonFiniteFeaturesGiveZeroDelta) {
  const Policy policy(make_model());
  for (const double bad : {nan, inf, -inf}) {
    Features f{};
    f[5] = bad;
    Delta d{1.0, 1.0, 1.0};
    EXPECT_EQ(policy.predict(f, d), PredictStatus::invalid_input);
    EXPECT_EQ(d, (Delta{0.0, 0.0, 0.0}));
  }
}

TEST(Policy, SetLimitsValidatesFirst) {
  Policy policy(make_model());
  uslc::OutputLimits tight{Eigen::Vector3d(0.1, 0.2, 0.3), 0.25};
  policy.set_limits(tight);
  EXPECT_EQ(policy.limits().max_abs, tight.max_abs);
  uslc::OutputLimits bad{Eigen::Vector2d(0.1, 0.2), 0.25};
  EXPECT_THROW(policy.set_limits(bad), std::invalid_argument);
  bad = {Eigen::Vector3d(0.1, -0.2, 0.3), 0.25};
  EXPECT_THROW(policy.set_limits(bad), std::invalid_argument);
  EXPECT_EQ(policy.limits().max_abs, tight.max_abs);  // unchanged by the refusals
}

TEST(Policy, MetadataAccessors) {
  const Policy policy(make_model());
  EXPECT_EQ(policy.layer_sizes(), (std::vector<int>{kFeatureCount, 64, 64, 3}));
  EXPECT_EQ(policy.activation(), "tanh");
  EXPECT_EQ(policy.label_space(), uslc::LabelSpace::log_gain);
  EXPECT_EQ(policy.feature_names().size(), static_cast<std::size_t>(kFeatureCount));
  EXPECT_EQ(policy.output_names()[2], "d2");
  EXPECT_EQ(policy.training_metadata()["seed"], 1);
  ASSERT_TRUE(policy.validation_loss().has_value());
  EXPECT_DOUBLE_EQ(*policy.validation_loss(), 0.0125);
  PolicyModel m = make_model();
  m.training = nlohmann::json::object();
  EXPECT_FALSE(Policy(m).validation_loss().has_value());
}

TEST(Policy, SaveLoadRoundTripGivesBitIdenticalPredictions) {
  const Policy policy(make_model(7));
  const fs::path p = scratch("round_trip.json");
  policy.save(p);
  const Policy back = Policy::load(p);
  std::mt19937_64 e(3);
  for (int trial = 0; trial < 2000; ++trial) {
    const Features f = random_features(e);
    Delta a, b;
    const auto sa = policy.predict(f, a);
    const auto sb = back.predict(f, b);
    EXPECT_EQ(sa, sb);
    EXPECT_EQ(a, b);  // bit for bit
  }
  EXPECT_EQ(back.training_metadata(), policy.training_metadata());
}

TEST(Policy, LoadRefusesBadFilesNamingThem) {
  const auto error_of = [](const fs::path& p) -> std::string {
    try {
      Policy::load(p);
    } catch (const std::runtime_error& e) {
      return e.what();
    }
    return "";
  };
  const fs::path missing = scratch("missing.json");
  fs::remove(missing);
  EXPECT_NE(error_of(missing).find(missing.string()), std::string::npos);
  // A valid model file of the wrong shape for a policy.
  PolicyModel two_outputs = make_model(1, {kFeatureCount, 8, 2});
  const fs::path wrong = scratch("two_outputs.json");
  uslc::save_model(two_outputs, wrong);
  const std::string msg = error_of(wrong);
  EXPECT_NE(msg.find(wrong.string()), std::string::npos) << msg;
  EXPECT_NE(msg.find("a policy needs " + std::to_string(kFeatureCount) + " -> 3"), std::string::npos) << msg;
  // Features renamed: the default expectation is uslc::feature_names().
  PolicyModel renamed = make_model();
  renamed.feature_names[0] = "overshoot_percent";
  const fs::path renamed_path = scratch("renamed.json");
  uslc::save_model(renamed, renamed_path);
  EXPECT_NE(error_of(renamed_path).find("features do not match"), std::string::npos);
  const std::vector<std::string_view> custom(renamed.feature_names.begin(), renamed.feature_names.end());
  EXPECT_NO_THROW(Policy::load(renamed_path, custom));
}

TEST(Policy, AFailedLoadLeavesTheOldPolicyWhole) {
  Policy policy(make_model(2));
  const fs::path p = scratch("cut.json");
  policy.save(p);
  const auto size = fs::file_size(p);
  fs::resize_file(p, size / 2);
  std::mt19937_64 e(5);
  const Features f = random_features(e);
  Delta before, after;
  policy.predict(f, before);
  EXPECT_THROW(policy = Policy::load(p), std::runtime_error);
  policy.predict(f, after);
  EXPECT_EQ(before, after);
}

TEST(Policy, PredictIsNoexceptAndAllocationFree) {
  const Policy policy(make_model(3));
  Features f{};
  Delta d{};
  static_assert(noexcept(policy.predict(f, d)));
  static_assert(noexcept(policy.predict_unlimited(f, d)));
  std::mt19937_64 e(9);
  std::vector<Features> inputs;
  for (int i = 0; i < 100; ++i) inputs.push_back(random_features(e));
  inputs[7][3] = nan;  // the invalid path too
  double sum = 0.0;
  uslc::test::AllocationCounter counter;
  for (int i = 0; i < 10000; ++i) {
    policy.predict(inputs[static_cast<std::size_t>(i % 100)], d);
    sum += d[0];
  }
  EXPECT_EQ(counter.count(), 0u);
  EXPECT_TRUE(std::isfinite(sum));
}

TEST(Policy, CopiesServeOneThreadEach) {
  const Policy policy(make_model(5));
  std::mt19937_64 e(6);
  std::vector<Features> inputs;
  for (int i = 0; i < 1000; ++i) inputs.push_back(random_features(e));
  std::vector<Delta> serial(inputs.size());
  for (std::size_t i = 0; i < inputs.size(); ++i) policy.predict(inputs[i], serial[i]);
  std::vector<std::vector<Delta>> results(3, std::vector<Delta>(inputs.size()));
  std::vector<std::thread> threads;
  for (std::size_t t = 0; t < results.size(); ++t) {
    threads.emplace_back([&, t, copy = policy]() {
      for (int repeat = 0; repeat < 5; ++repeat) {
        for (std::size_t i = 0; i < inputs.size(); ++i) copy.predict(inputs[i], results[t][i]);
      }
    });
  }
  for (auto& th : threads) th.join();
  for (const auto& r : results) EXPECT_EQ(r, serial);
}

}  // namespace
