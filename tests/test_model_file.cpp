//! Tests of policy/model_file: the JSON layout, checksum, exact round trip, compactness, atomic
//! save, and every refusal of a bad file with a message naming the file and the problem.

#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <limits>
#include <random>
#include <sstream>
#include <stdexcept>
#include <string>

#include "uslc/policy/features.hpp"
#include "uslc/policy/model_file.hpp"
#include "uslc/policy/trainer.hpp"

namespace {

namespace fs = std::filesystem;
using nlohmann::json;
using uslc::PolicyModel;

//! A complete kFeatureCount -> 64 -> 64 -> 3 model with full-precision random values.
PolicyModel make_model(std::uint64_t seed = 1, std::vector<int> sizes = {uslc::kFeatureCount, 64, 64, 3}) {
  PolicyModel m;
  m.network = uslc::Mlp::glorot_uniform(sizes, seed);
  std::mt19937_64 e(seed);
  std::normal_distribution<double> n(0.0, 1.0);
  for (int l = 0; l < m.network.layer_count(); ++l) {
    for (Eigen::Index i = 0; i < m.network.bias(l).size(); ++i) m.network.bias(l)[i] = 0.1 * n(e);
  }
  const int n_in = sizes.front(), n_out = sizes.back();
  if (n_in == uslc::kFeatureCount) {
    for (const auto name : uslc::feature_names()) m.feature_names.emplace_back(name);
  } else {
    for (int i = 0; i < n_in; ++i) m.feature_names.push_back(std::string(1, 'x').append(std::to_string(i)));
  }
  for (int k = 0; k < n_out; ++k) m.output_names.push_back(std::string(1, 'y').append(std::to_string(k)));
  m.label_space = uslc::LabelSpace::log_gain;
  m.normalisation.input_mean = Eigen::VectorXd::NullaryExpr(n_in, [&] { return n(e); });
  m.normalisation.input_std = Eigen::VectorXd::NullaryExpr(n_in, [&] { return 0.5 + std::abs(n(e)); });
  m.normalisation.output_mean = Eigen::VectorXd::NullaryExpr(n_out, [&] { return 0.1 * n(e); });
  m.normalisation.output_std = Eigen::VectorXd::NullaryExpr(n_out, [&] { return 0.3 + std::abs(n(e)); });
  m.limits.max_abs = Eigen::VectorXd::Constant(n_out, 1.5);
  m.limits.max_norm = 2.0;
  m.training = {{"seed", seed}, {"rows", 1000}, {"plant_families", {"second_order"}},
                {"best_validation_loss", 0.0123}};
  return m;
}

class ModelFile : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::path(USLC_BINARY_DIR) / "test_model_file" /
           ::testing::UnitTest::GetInstance()->current_test_info()->name();
    fs::remove_all(dir_);
    fs::create_directories(dir_);
  }
  fs::path path(const std::string& name) const { return dir_ / name; }
  static std::string read(const fs::path& p) {
    std::ifstream in(p, std::ios::binary);
    std::ostringstream s;
    s << in.rdbuf();
    return s.str();
  }
  static void write(const fs::path& p, const std::string& text) {
    std::ofstream(p, std::ios::binary) << text;
  }
  //! A document edited and re-checksummed, as a tool or an attacker could produce it.
  void write_edited(const fs::path& p, const std::function<void(json&)>& edit) const {
    json doc = uslc::model_to_json(make_model());
    edit(doc);
    doc["checksum"] = uslc::model_checksum(doc);
    write(p, doc.dump());
  }
  //! The message of the error load_model throws, "" if it does not throw.
  static std::string load_error(const fs::path& p,
                                std::span<const std::string_view> expected = {}) {
    try {
      uslc::load_model(p, expected);
    } catch (const std::runtime_error& e) {
      return e.what();
    }
    return "";
  }
  fs::path dir_;
};

#define EXPECT_REFUSED(p, fragment)                                                \
  do {                                                                             \
    const std::string msg = load_error(p);                                         \
    EXPECT_NE(msg.find((p).string()), std::string::npos) << msg;                   \
    EXPECT_NE(msg.find(fragment), std::string::npos) << "message: " << msg;        \
  } while (0)

// ---------------------------------------------------------------------------------------------
// Layout and checksum

TEST_F(ModelFile, DocumentHasTheDocumentedKeys) {
  const json doc = uslc::model_to_json(make_model());
  EXPECT_EQ(doc["format"], "uslc-policy");
  EXPECT_EQ(doc["version"], 1);
  EXPECT_EQ(doc["architecture"]["layers"], json({uslc::kFeatureCount, 64, 64, 3}));
  EXPECT_EQ(doc["architecture"]["activation"], "tanh");
  EXPECT_EQ(doc["features"].size(), static_cast<std::size_t>(uslc::kFeatureCount));
  EXPECT_EQ(doc["features"][0], "paper_overshoot");
  EXPECT_EQ(doc["outputs"], json({"y0", "y1", "y2"}));
  EXPECT_EQ(doc["label_space"], "log_gain");
  EXPECT_EQ(doc["normalisation"]["input_std"].size(), static_cast<std::size_t>(uslc::kFeatureCount));
  EXPECT_EQ(doc["limits"]["max_abs"].size(), 3u);
  ASSERT_EQ(doc["weights"].size(), 3u);
  EXPECT_EQ(doc["weights"][1]["w"].size(), 64u);     // rows = outputs of the layer
  EXPECT_EQ(doc["weights"][0]["w"][0].size(), static_cast<std::size_t>(uslc::kFeatureCount));  // columns = inputs
  EXPECT_EQ(doc["weights"][2]["b"].size(), 3u);
  EXPECT_EQ(doc["training"]["rows"], 1000);
  const std::string checksum = doc["checksum"];
  EXPECT_EQ(checksum.rfind("fnv1a64:", 0), 0u);
  EXPECT_EQ(checksum.size(), 8u + 16u);
}

TEST_F(ModelFile, ChecksumIsFnv1a64OfTheCanonicalDumpWithoutTheChecksum) {
  // FNV-1a 64 test vectors: "" -> cbf29ce484222325 (the empty object dumps as "{}", computed
  // independently below), and the key is dropped before hashing.
  const auto fnv = [](const std::string& s) {
    std::uint64_t h = 0xcbf29ce484222325ull;
    for (unsigned char c : s) h = (h ^ c) * 0x100000001b3ull;
    char hex[17];
    std::snprintf(hex, sizeof hex, "%016llx", static_cast<unsigned long long>(h));
    return "fnv1a64:" + std::string(hex);
  };
  EXPECT_EQ(fnv("a"), "fnv1a64:af63dc4c8601ec8c");  // the published vector for "a"
  json doc = {{"b", 1}, {"a", {1.5, "x"}}};
  EXPECT_EQ(uslc::model_checksum(doc), fnv(R"({"a":[1.5,"x"],"b":1})"));
  doc["checksum"] = "fnv1a64:0000000000000000";
  EXPECT_EQ(uslc::model_checksum(doc), fnv(R"({"a":[1.5,"x"],"b":1})"));
}

TEST_F(ModelFile, ChecksumDoesNotDependOnTheFileLayout) {
  // Re-indented by another tool: same content, same checksum, still loads.
  const json doc = uslc::model_to_json(make_model());
  write(path("pretty.json"), doc.dump(2));
  EXPECT_NO_THROW(uslc::load_model(path("pretty.json")));
}

// ---------------------------------------------------------------------------------------------
// Round trip and size

TEST_F(ModelFile, RoundTripIsExact) {
  const PolicyModel m = make_model(3);
  uslc::save_model(m, path("m.json"));
  const PolicyModel back = uslc::load_model(path("m.json"), uslc::feature_names());
  EXPECT_EQ(back.network.layer_sizes(), m.network.layer_sizes());
  EXPECT_EQ(back.network.parameters(), m.network.parameters());  // bit for bit
  EXPECT_EQ(back.feature_names, m.feature_names);
  EXPECT_EQ(back.output_names, m.output_names);
  EXPECT_EQ(back.label_space, m.label_space);
  EXPECT_EQ(back.normalisation.input_mean, m.normalisation.input_mean);
  EXPECT_EQ(back.normalisation.input_std, m.normalisation.input_std);
  EXPECT_EQ(back.normalisation.output_mean, m.normalisation.output_mean);
  EXPECT_EQ(back.normalisation.output_std, m.normalisation.output_std);
  EXPECT_EQ(back.limits.max_abs, m.limits.max_abs);
  EXPECT_EQ(back.limits.max_norm, m.limits.max_norm);
  EXPECT_EQ(back.training, m.training);
  // Saving the reloaded model gives the same bytes.
  uslc::save_model(back, path("again.json"));
  EXPECT_EQ(read(path("again.json")), read(path("m.json")));
}

TEST_F(ModelFile, PaperDeltaLabelSpaceRoundTrips) {
  PolicyModel m = make_model(2, {3, 4, 2});
  m.label_space = uslc::LabelSpace::paper_delta;
  uslc::save_model(m, path("m.json"));
  EXPECT_EQ(uslc::load_model(path("m.json")).label_space, uslc::LabelSpace::paper_delta);
}

TEST_F(ModelFile, ShippedArchitectureIsCompact) {
  // Rounded to 9 digits as the trainer leaves it: ~13 bytes per parameter, so about 70 kB for
  // the shipped 17-64-64-3 (5507 parameters) and 250 kB for 17-128-128-3.
  PolicyModel m = make_model(5);
  const std::size_t full = uslc::model_to_text(m).size();
  uslc::round_model(m, 9);
  const std::size_t rounded = uslc::model_to_text(m).size();
  EXPECT_LT(rounded, full);
  EXPECT_LT(rounded, 128u * 1024u);
  PolicyModel wide = make_model(5, {uslc::kFeatureCount, 128, 128, 3});
  uslc::round_model(wide, 9);
  EXPECT_LT(uslc::model_to_text(wide).size(), 1024u * 1024u);
  std::printf("model file: %d-64-64-3 %zu bytes (%zu at full precision), %d-128-128-3 %zu bytes\n",
              uslc::kFeatureCount,
              rounded, full, uslc::kFeatureCount, uslc::model_to_text(wide).size());
}

TEST_F(ModelFile, RoundingIsIdempotentAndReloadsExactly) {
  PolicyModel m = make_model(6);
  uslc::round_model(m, 9);
  const Eigen::VectorXd once = m.network.parameters();
  uslc::round_model(m, 9);
  EXPECT_EQ(m.network.parameters(), once);
  uslc::save_model(m, path("m.json"));
  EXPECT_EQ(uslc::load_model(path("m.json")).network.parameters(), once);
  EXPECT_THROW(uslc::round_model(m, 0), std::invalid_argument);
  EXPECT_THROW(uslc::round_model(m, 18), std::invalid_argument);
}

// ---------------------------------------------------------------------------------------------
// Saving

TEST_F(ModelFile, SaveIsAtomicAndLeavesNoTemporaryFile) {
  uslc::save_model(make_model(1), path("m.json"));
  uslc::save_model(make_model(2), path("m.json"));  // replaces the first
  EXPECT_EQ(uslc::load_model(path("m.json")).training["seed"], 2);
  int files = 0;
  for ([[maybe_unused]] const auto& entry : fs::directory_iterator(dir_)) ++files;
  EXPECT_EQ(files, 1);
}

TEST_F(ModelFile, SaveIntoAMissingFolderThrowsNamingThePath) {
  const fs::path p = path("missing") / "m.json";
  try {
    uslc::save_model(make_model(), p);
    FAIL() << "no throw";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find(p.string()), std::string::npos) << e.what();
  }
}

TEST_F(ModelFile, SaveRefusesAnInvalidModel) {
  PolicyModel m = make_model();
  m.network.mutable_parameters()[10] = std::numeric_limits<double>::quiet_NaN();
  EXPECT_THROW(uslc::save_model(m, path("m.json")), std::invalid_argument);
  EXPECT_FALSE(fs::exists(path("m.json")));
  m = make_model();
  m.feature_names.pop_back();
  EXPECT_THROW(uslc::save_model(m, path("m.json")), std::invalid_argument);
  m = make_model();
  m.output_names[1] = m.output_names[0];
  EXPECT_THROW(uslc::model_to_json(m), std::invalid_argument);
  m = make_model();
  m.normalisation.input_std[3] = 0.0;
  EXPECT_THROW(uslc::model_to_json(m), std::invalid_argument);
  m = make_model();
  m.limits.max_abs[0] = -1.0;
  EXPECT_THROW(uslc::model_to_json(m), std::invalid_argument);
  m = make_model();
  m.training = json::array();
  EXPECT_THROW(uslc::model_to_json(m), std::invalid_argument);
}

// ---------------------------------------------------------------------------------------------
// Refusals

TEST_F(ModelFile, RefusesAMissingOrEmptyFile) {
  EXPECT_REFUSED(path("nothing.json"), "cannot read");
  write(path("empty.json"), "");
  EXPECT_REFUSED(path("empty.json"), "empty file");
}

TEST_F(ModelFile, RefusesCorruptJson) {
  std::string text = uslc::model_to_text(make_model());
  text[text.size() / 2] = '}';
  write(path("bad.json"), text);
  EXPECT_REFUSED(path("bad.json"), "corrupt: not valid JSON");
  write(path("number.json"), R"({"format": "uslc-policy", "x": 1e999})");
  EXPECT_REFUSED(path("number.json"), "corrupt");
}

// Found while fuzzing: 400 KB of nested arrays crashed the reader (stack overflow in the
// checksum's dump). Nesting is bounded while parsing; a real model is 3 levels deep.
TEST_F(ModelFile, RefusesDeeplyNestedJson) {
  const std::string deep = std::string(200000, '[') + std::string(200000, ']');
  write(path("deep.json"), R"({"format":"uslc-policy","version":1,"checksum":"x","training":)" + deep + "}");
  EXPECT_REFUSED(path("deep.json"), "corrupt: JSON nested deeper than 64 levels");
  const std::string ok = std::string(60, '[') + std::string(60, ']');
  write(path("nested.json"), R"({"format":"uslc-policy","version":1,"checksum":"x","training":)" + ok + "}");
  EXPECT_REFUSED(path("nested.json"), "checksum mismatch");  // parsed, then refused as usual
}

TEST_F(ModelFile, RefusesATruncatedFile) {
  const std::string text = uslc::model_to_text(make_model());
  for (const std::size_t keep : {text.size() / 3, text.size() - 3}) {
    write(path("cut.json"), text.substr(0, keep));
    EXPECT_REFUSED(path("cut.json"), "truncated");
  }
}

TEST_F(ModelFile, RefusesAnOtherFormat) {
  write(path("other.json"), R"({"format": "onnx", "version": 1})");
  EXPECT_REFUSED(path("other.json"), "not a uslc-policy model");
  write(path("array.json"), "[1, 2, 3]");
  EXPECT_REFUSED(path("array.json"), "not a JSON object");
  write(path("none.json"), R"({"version": 1})");
  EXPECT_REFUSED(path("none.json"), "\"format\" is missing");
}

TEST_F(ModelFile, RefusesAnOtherVersion) {
  write_edited(path("v2.json"), [](json& d) { d["version"] = 2; });
  EXPECT_REFUSED(path("v2.json"), "unsupported version 2 (this build reads version 1)");
  write_edited(path("vs.json"), [](json& d) { d["version"] = "1"; });
  EXPECT_REFUSED(path("vs.json"), "version");
}

TEST_F(ModelFile, RefusesAChecksumMismatch) {
  // One weight altered without updating the checksum.
  json doc = uslc::model_to_json(make_model());
  doc["weights"][1]["w"][5][7] = 0.5;
  write(path("tampered.json"), doc.dump());
  EXPECT_REFUSED(path("tampered.json"), "checksum mismatch");
  doc.erase("checksum");
  write(path("unsigned.json"), doc.dump());
  EXPECT_REFUSED(path("unsigned.json"), "missing \"checksum\"");
}

TEST_F(ModelFile, RefusesWeightSizesThatDoNotMatchTheLayers) {
  write_edited(path("rows.json"), [](json& d) { d["weights"][1]["w"].erase(0); });
  EXPECT_REFUSED(path("rows.json"), "weights[1].w must have 64 rows");
  write_edited(path("cols.json"), [](json& d) { d["weights"][0]["w"][3].push_back(0.0); });
  EXPECT_REFUSED(path("cols.json"), "weights[0].w[3] has " + std::to_string(uslc::kFeatureCount + 1) + " values, the layers need " + std::to_string(uslc::kFeatureCount));
  write_edited(path("bias.json"), [](json& d) { d["weights"][2]["b"].erase(0); });
  EXPECT_REFUSED(path("bias.json"), "weights[2].b has 2 values");
  write_edited(path("layers.json"), [](json& d) { d["weights"].erase(2); });
  EXPECT_REFUSED(path("layers.json"), "weights must be an array of 3 layers");
  write_edited(path("arch.json"), [](json& d) { d["architecture"]["layers"][1] = 0; });
  EXPECT_REFUSED(path("arch.json"), "architecture.layers[1]");
  write_edited(path("act.json"), [](json& d) { d["architecture"]["activation"] = "relu"; });
  EXPECT_REFUSED(path("act.json"), "architecture.activation \"relu\" is not \"tanh\"");
}

TEST_F(ModelFile, RefusesNonFiniteOrNonNumericWeights) {
  // JSON has no NaN: a NaN written by a careless tool becomes null.
  write_edited(path("null.json"), [](json& d) { d["weights"][0]["w"][2][1] = nullptr; });
  EXPECT_REFUSED(path("null.json"), "weights[0].w[2][1] is not a number (null)");
  write_edited(path("text.json"), [](json& d) { d["normalisation"]["output_std"][0] = "1"; });
  EXPECT_REFUSED(path("text.json"), "normalisation.output_std[0] is not a number");
}

TEST_F(ModelFile, RefusesInconsistentNamesNormalisationAndLimits) {
  write_edited(path("features.json"), [](json& d) { d["features"].erase(11); });
  EXPECT_REFUSED(path("features.json"), "features has " + std::to_string(uslc::kFeatureCount - 1) + " names, the layers need " + std::to_string(uslc::kFeatureCount));
  write_edited(path("dup.json"), [](json& d) { d["outputs"][2] = "y0"; });
  EXPECT_REFUSED(path("dup.json"), "inconsistent model: PolicyModel: duplicate output names");
  write_edited(path("mean.json"), [](json& d) { d["normalisation"]["input_mean"].erase(0); });
  EXPECT_REFUSED(path("mean.json"), "normalisation.input_mean has " + std::to_string(uslc::kFeatureCount - 1) + " values");
  write_edited(path("std.json"), [](json& d) { d["normalisation"]["input_std"][4] = -1.0; });
  EXPECT_REFUSED(path("std.json"), "inconsistent model");
  EXPECT_REFUSED(path("std.json"), "input_std[4]");
  write_edited(path("limit.json"), [](json& d) { d["limits"]["max_norm"] = -2.0; });
  EXPECT_REFUSED(path("limit.json"), "max_norm");
  write_edited(path("space.json"), [](json& d) { d["label_space"] = "gains"; });
  EXPECT_REFUSED(path("space.json"), "label_space \"gains\"");
  write_edited(path("training.json"), [](json& d) { d["training"] = 3; });
  EXPECT_REFUSED(path("training.json"), "training is not an object");
  write_edited(path("missing.json"), [](json& d) { d.erase("limits"); });
  EXPECT_REFUSED(path("missing.json"), "missing \"limits\"");
}

TEST_F(ModelFile, RefusesFeaturesOtherThanTheCallerExpects) {
  uslc::save_model(make_model(), path("m.json"));
  std::vector<std::string_view> expected(uslc::feature_names().begin(), uslc::feature_names().end());
  EXPECT_EQ(load_error(path("m.json"), expected), "");
  std::swap(expected[2], expected[3]);  // same names, other order
  const std::string swapped = load_error(path("m.json"), expected);
  EXPECT_NE(swapped.find("features do not match"), std::string::npos) << swapped;
  EXPECT_NE(swapped.find(path("m.json").string()), std::string::npos);
  expected.pop_back();  // other count
  const std::string fewer = load_error(path("m.json"), expected);
  EXPECT_NE(fewer.find("the model has " + std::to_string(uslc::kFeatureCount)), std::string::npos) << fewer;
  EXPECT_NE(fewer.find("the caller expects " + std::to_string(uslc::kFeatureCount - 1)), std::string::npos) << fewer;
}

TEST_F(ModelFile, RefusesAnOversizedFileUnread) {
  {
    std::ofstream(path("big.json")) << "{";
  }
  fs::resize_file(path("big.json"), uslc::kMaxModelFileBytes + 1);  // sparse: quick
  EXPECT_REFUSED(path("big.json"), "file too large");
}

TEST_F(ModelFile, DistributionHelpers) {
  Eigen::MatrixXd x(4, 2), y(4, 1);
  x << 1, 5, 2, 5, 3, 5, 4, 5;  // second column constant
  y << 10, -10, 0, 20;
  const auto n = uslc::Normalisation::from_data(x, y);
  EXPECT_DOUBLE_EQ(n.input_mean[0], 2.5);
  EXPECT_DOUBLE_EQ(n.input_std[0], std::sqrt(1.25));  // population std
  EXPECT_DOUBLE_EQ(n.input_std[1], uslc::Normalisation::kStdFloor);
  EXPECT_DOUBLE_EQ(n.output_mean[0], 5.0);
  // Quantiles of |y| = {0, 10, 10, 20}: q = 0.5 -> 10, q = 1 -> 20, q = 0.9 -> 10 + 0.7*10.
  EXPECT_DOUBLE_EQ(uslc::OutputLimits::from_labels(y, 0.5).max_abs[0], 10.0);
  EXPECT_DOUBLE_EQ(uslc::OutputLimits::from_labels(y, 1.0).max_abs[0], 20.0);
  EXPECT_NEAR(uslc::OutputLimits::from_labels(y, 0.9).max_abs[0], 17.0, 1e-12);
  Eigen::MatrixXd y2(2, 2);
  y2 << 3, 4, 0, 1;  // row norms 5 and 1
  EXPECT_DOUBLE_EQ(uslc::OutputLimits::from_labels(y2, 1.0).max_norm, 5.0);
  EXPECT_THROW(uslc::OutputLimits::from_labels(y2, 1.5), std::invalid_argument);
  EXPECT_THROW(uslc::Normalisation::from_data(x, y2), std::invalid_argument);
  EXPECT_EQ(uslc::parse_label_space("log_gain"), uslc::LabelSpace::log_gain);
  EXPECT_EQ(uslc::parse_label_space("paper_delta"), uslc::LabelSpace::paper_delta);
  EXPECT_FALSE(uslc::parse_label_space("delta").has_value());
}

}  // namespace
