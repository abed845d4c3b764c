#include "uslc/policy/model_file.hpp"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <set>
#include <sstream>
#include <stdexcept>

#include "uslc/io/files.hpp"

namespace uslc {
namespace {

using nlohmann::json;

[[noreturn]] void fail(const std::string& problem) { throw std::runtime_error(problem); }

std::string count_text(std::size_t n, const char* what) {
  return std::to_string(n) + " " + what;
}

json vector_to_json(const Eigen::VectorXd& v) {
  json a = json::array();
  for (Eigen::Index i = 0; i < v.size(); ++i) a.push_back(v[i]);
  return a;
}

const json& member(const json& object, const char* key, const std::string& where) {
  const auto it = object.find(key);
  if (it == object.end()) fail(where + ": missing \"" + key + "\"");
  return *it;
}

double finite_number(const json& value, const std::string& where) {
  if (!value.is_number()) fail(where + " is not a number (" + value.dump() + ")");
  const double v = value.get<double>();
  if (!std::isfinite(v)) fail(where + " is not finite");
  return v;
}

//! A JSON array of exactly n finite numbers.
Eigen::VectorXd number_vector(const json& value, std::size_t n, const std::string& where) {
  if (!value.is_array()) fail(where + " is not an array");
  if (value.size() != n) {
    fail(where + " has " + count_text(value.size(), "values") + ", the layers need " +
         std::to_string(n));
  }
  Eigen::VectorXd out(static_cast<Eigen::Index>(n));
  for (std::size_t i = 0; i < n; ++i) {
    out[static_cast<Eigen::Index>(i)] =
        finite_number(value[i], where + "[" + std::to_string(i) + "]");
  }
  return out;
}

std::vector<std::string> name_list(const json& value, std::size_t n, const std::string& where) {
  if (!value.is_array()) fail(where + " is not an array");
  if (value.size() != n) {
    fail(where + " has " + count_text(value.size(), "names") + ", the layers need " +
         std::to_string(n));
  }
  std::vector<std::string> out;
  for (std::size_t i = 0; i < n; ++i) {
    if (!value[i].is_string()) fail(where + "[" + std::to_string(i) + "] is not a string");
    out.push_back(value[i].get<std::string>());
  }
  return out;
}

double round_to_digits(double x, int digits) {
  if (!std::isfinite(x) || x == 0.0) return x;
  char buffer[64];
  const auto written =
      std::to_chars(buffer, buffer + sizeof buffer, x, std::chars_format::general, digits);
  double back = x;
  std::from_chars(buffer, written.ptr, back);
  return back;
}

void round_vector(Eigen::VectorXd& v, int digits) {
  for (Eigen::Index i = 0; i < v.size(); ++i) v[i] = round_to_digits(v[i], digits);
}

void check_names(const std::vector<std::string>& names, std::size_t n, const char* what) {
  if (names.size() != n) {
    throw std::invalid_argument(std::string("PolicyModel: ") + count_text(names.size(), what) +
                                " for " + std::to_string(n) + " network values");
  }
  std::set<std::string> seen;
  for (const auto& name : names) {
    if (name.empty()) throw std::invalid_argument(std::string("PolicyModel: empty ") + what);
    if (!seen.insert(name).second) {
      throw std::invalid_argument(std::string("PolicyModel: duplicate ") + what + " \"" + name +
                                  "\"");
    }
  }
}

void check_vector(const Eigen::VectorXd& v, int n, double lowest, const char* what) {
  if (v.size() != n) {
    throw std::invalid_argument(std::string("PolicyModel: ") + what + " has " +
                                std::to_string(v.size()) + " values, the network needs " +
                                std::to_string(n));
  }
  for (Eigen::Index i = 0; i < v.size(); ++i) {
    if (!std::isfinite(v[i]) || v[i] < lowest) {
      throw std::invalid_argument(std::string("PolicyModel: ") + what + "[" + std::to_string(i) +
                                  "] = " + std::to_string(v[i]) + " is not finite or below " +
                                  std::to_string(lowest));
    }
  }
}

}  // namespace

std::string_view to_string(LabelSpace space) noexcept {
  return space == LabelSpace::log_gain ? "log_gain" : "paper_delta";
}

std::optional<LabelSpace> parse_label_space(std::string_view text) noexcept {
  if (text == "log_gain") return LabelSpace::log_gain;
  if (text == "paper_delta") return LabelSpace::paper_delta;
  return std::nullopt;
}

Normalisation Normalisation::from_data(const Eigen::MatrixXd& x, const Eigen::MatrixXd& y) {
  if (x.rows() < 1 || x.rows() != y.rows()) {
    throw std::invalid_argument("Normalisation::from_data: need >= 1 row and as many in y (x has " +
                                std::to_string(x.rows()) + ", y " + std::to_string(y.rows()) + ")");
  }
  const auto stats = [](const Eigen::MatrixXd& m, Eigen::VectorXd& mean, Eigen::VectorXd& sd) {
    mean = m.colwise().mean().transpose();
    sd.resize(m.cols());
    for (Eigen::Index j = 0; j < m.cols(); ++j) {
      const double var = (m.col(j).array() - mean[j]).square().mean();
      sd[j] = std::max(std::sqrt(var), kStdFloor);
    }
  };
  Normalisation n;
  stats(x, n.input_mean, n.input_std);
  stats(y, n.output_mean, n.output_std);
  return n;
}

OutputLimits OutputLimits::from_labels(const Eigen::MatrixXd& y, double quantile) {
  if (y.rows() < 1 || !(quantile >= 0.0 && quantile <= 1.0)) {
    throw std::invalid_argument("OutputLimits::from_labels: need >= 1 row and 0 <= quantile <= 1 (got " +
                                std::to_string(y.rows()) + " rows, quantile " +
                                std::to_string(quantile) + ")");
  }
  const auto quantile_of = [quantile](std::vector<double> v) {
    std::sort(v.begin(), v.end());
    const double at = quantile * static_cast<double>(v.size() - 1);
    const auto lo = static_cast<std::size_t>(std::floor(at));
    const std::size_t hi = std::min(lo + 1, v.size() - 1);
    return v[lo] + (at - static_cast<double>(lo)) * (v[hi] - v[lo]);
  };
  OutputLimits limits;
  limits.max_abs.resize(y.cols());
  std::vector<double> column(static_cast<std::size_t>(y.rows()));
  for (Eigen::Index j = 0; j < y.cols(); ++j) {
    for (Eigen::Index i = 0; i < y.rows(); ++i) column[static_cast<std::size_t>(i)] = std::abs(y(i, j));
    limits.max_abs[j] = quantile_of(column);
  }
  for (Eigen::Index i = 0; i < y.rows(); ++i) column[static_cast<std::size_t>(i)] = y.row(i).norm();
  limits.max_norm = quantile_of(column);
  return limits;
}

void PolicyModel::validate() const {
  if (network.layer_count() < 1) throw std::invalid_argument("PolicyModel: the network is empty");
  const int n_in = network.input_size();
  const int n_out = network.output_size();
  check_names(feature_names, static_cast<std::size_t>(n_in), "feature names");
  check_names(output_names, static_cast<std::size_t>(n_out), "output names");
  if (!network.all_finite()) throw std::invalid_argument("PolicyModel: a network weight is not finite");
  const double lowest = -std::numeric_limits<double>::infinity();
  check_vector(normalisation.input_mean, n_in, lowest, "input_mean");
  check_vector(normalisation.input_std, n_in, Normalisation::kStdFloor, "input_std");
  check_vector(normalisation.output_mean, n_out, lowest, "output_mean");
  check_vector(normalisation.output_std, n_out, Normalisation::kStdFloor, "output_std");
  check_vector(limits.max_abs, n_out, 0.0, "max_abs");
  if (!std::isfinite(limits.max_norm) || limits.max_norm < 0.0) {
    throw std::invalid_argument("PolicyModel: max_norm = " + std::to_string(limits.max_norm) +
                                " is not finite and >= 0");
  }
  if (!training.is_object()) throw std::invalid_argument("PolicyModel: training metadata is not an object");
}

void round_model(PolicyModel& model, int digits) {
  if (digits < 1 || digits > 17) {
    throw std::invalid_argument("round_model: digits = " + std::to_string(digits) +
                                ", must be in [1, 17]");
  }
  Eigen::VectorXd p = model.network.parameters();
  round_vector(p, digits);
  model.network.set_parameters(p);
  round_vector(model.normalisation.input_mean, digits);
  round_vector(model.normalisation.input_std, digits);
  round_vector(model.normalisation.output_mean, digits);
  round_vector(model.normalisation.output_std, digits);
  // Rounding must not push a std below the floor (a floored std is exactly 1e-8 already).
  model.normalisation.input_std = model.normalisation.input_std.cwiseMax(Normalisation::kStdFloor);
  model.normalisation.output_std = model.normalisation.output_std.cwiseMax(Normalisation::kStdFloor);
  round_vector(model.limits.max_abs, digits);
  model.limits.max_norm = round_to_digits(model.limits.max_norm, digits);
}

std::string model_checksum(const json& document) {
  json copy = document;
  if (copy.is_object()) copy.erase("checksum");
  const std::string text = copy.dump();
  std::uint64_t h = 0xcbf29ce484222325ull;  // FNV-1a 64 offset basis
  for (const unsigned char c : text) {
    h ^= c;
    h *= 0x100000001b3ull;  // FNV 64 prime
  }
  char hex[17];
  std::snprintf(hex, sizeof hex, "%016llx", static_cast<unsigned long long>(h));
  return std::string("fnv1a64:") + hex;
}

json model_to_json(const PolicyModel& model) {
  model.validate();
  json doc = json::object();
  doc["format"] = kModelFormat;
  doc["version"] = kModelVersion;
  doc["architecture"] = {{"layers", model.network.layer_sizes()},
                         {"activation", "tanh"},
                         {"output_activation", "linear"}};
  doc["features"] = model.feature_names;
  doc["outputs"] = model.output_names;
  doc["label_space"] = to_string(model.label_space);
  doc["normalisation"] = {{"input_mean", vector_to_json(model.normalisation.input_mean)},
                          {"input_std", vector_to_json(model.normalisation.input_std)},
                          {"output_mean", vector_to_json(model.normalisation.output_mean)},
                          {"output_std", vector_to_json(model.normalisation.output_std)}};
  doc["limits"] = {{"max_abs", vector_to_json(model.limits.max_abs)},
                   {"max_norm", model.limits.max_norm}};
  json layers = json::array();
  for (int l = 0; l < model.network.layer_count(); ++l) {
    const auto w = model.network.weights(l);
    json rows = json::array();
    for (Eigen::Index i = 0; i < w.rows(); ++i) {
      json row = json::array();
      for (Eigen::Index j = 0; j < w.cols(); ++j) row.push_back(w(i, j));
      rows.push_back(std::move(row));
    }
    layers.push_back({{"w", std::move(rows)}, {"b", vector_to_json(model.network.bias(l))}});
  }
  doc["weights"] = std::move(layers);
  doc["training"] = model.training;
  doc["checksum"] = model_checksum(doc);
  return doc;
}

std::string model_to_text(const PolicyModel& model) {
  const json doc = model_to_json(model);
  static constexpr const char* kOrder[] = {"format",        "version",  "checksum",
                                           "architecture",  "features", "outputs",
                                           "label_space",   "normalisation", "limits",
                                           "training",      "weights"};
  std::string out = "{\n";
  bool first = true;
  for (const char* key : kOrder) {
    if (!first) out += ",\n";
    first = false;
    out += ' ';
    out += json(key).dump();
    out += ": ";
    out += doc.at(key).dump();
  }
  out += "\n}\n";
  return out;
}

PolicyModel model_from_json(const json& doc, std::span<const std::string_view> expected_features) {
  if (!doc.is_object()) fail("not a JSON object");
  const auto format = doc.find("format");
  if (format == doc.end() || !format->is_string() || format->get<std::string>() != kModelFormat) {
    fail("not a uslc-policy model (\"format\" is " +
         (format == doc.end() ? std::string("missing") : format->dump()) + ")");
  }
  const auto version = doc.find("version");
  if (version == doc.end() || !version->is_number_integer()) fail("missing or non-integer \"version\"");
  if (version->get<std::int64_t>() != kModelVersion) {
    fail("unsupported version " + version->dump() + " (this build reads version " +
         std::to_string(kModelVersion) + ")");
  }
  const auto checksum = doc.find("checksum");
  if (checksum == doc.end() || !checksum->is_string()) fail("missing \"checksum\"");
  const std::string computed = model_checksum(doc);
  if (checksum->get<std::string>() != computed) {
    fail("checksum mismatch (file says " + checksum->get<std::string>() + ", content gives " +
         computed + "): the file was altered or damaged");
  }

  const json& arch = member(doc, "architecture", "architecture");
  const json& layers_json = member(arch, "layers", "architecture");
  if (!layers_json.is_array() || layers_json.size() < 2) {
    fail("architecture.layers must be an array of >= 2 sizes");
  }
  std::vector<int> sizes;
  for (std::size_t i = 0; i < layers_json.size(); ++i) {
    const json& s = layers_json[i];
    if (!s.is_number_integer() || s.get<std::int64_t>() < 1 || s.get<std::int64_t>() > 65536) {
      fail("architecture.layers[" + std::to_string(i) + "] = " + s.dump() +
           " is not a size in [1, 65536]");
    }
    sizes.push_back(s.get<int>());
  }
  const json& activation = member(arch, "activation", "architecture");
  if (activation != "tanh") fail("architecture.activation " + activation.dump() + " is not \"tanh\"");
  if (const auto out_act = arch.find("output_activation");
      out_act != arch.end() && *out_act != "linear") {
    fail("architecture.output_activation " + out_act->dump() + " is not \"linear\"");
  }
  const auto n_in = static_cast<std::size_t>(sizes.front());
  const auto n_out = static_cast<std::size_t>(sizes.back());

  PolicyModel model;
  model.network = Mlp(sizes);
  model.feature_names = name_list(member(doc, "features", "model"), n_in, "features");
  model.output_names = name_list(member(doc, "outputs", "model"), n_out, "outputs");
  const json& space = member(doc, "label_space", "model");
  const auto parsed_space =
      space.is_string() ? parse_label_space(space.get<std::string>()) : std::nullopt;
  if (!parsed_space) fail("label_space " + space.dump() + " is not \"log_gain\" or \"paper_delta\"");
  model.label_space = *parsed_space;

  const json& norm = member(doc, "normalisation", "normalisation");
  model.normalisation.input_mean =
      number_vector(member(norm, "input_mean", "normalisation"), n_in, "normalisation.input_mean");
  model.normalisation.input_std =
      number_vector(member(norm, "input_std", "normalisation"), n_in, "normalisation.input_std");
  model.normalisation.output_mean = number_vector(member(norm, "output_mean", "normalisation"),
                                                  n_out, "normalisation.output_mean");
  model.normalisation.output_std = number_vector(member(norm, "output_std", "normalisation"),
                                                 n_out, "normalisation.output_std");
  const json& limits = member(doc, "limits", "limits");
  model.limits.max_abs = number_vector(member(limits, "max_abs", "limits"), n_out, "limits.max_abs");
  model.limits.max_norm = finite_number(member(limits, "max_norm", "limits"), "limits.max_norm");

  const json& weights = member(doc, "weights", "model");
  if (!weights.is_array() || weights.size() != sizes.size() - 1) {
    fail("weights must be an array of " + std::to_string(sizes.size() - 1) +
         " layers (architecture.layers has " + std::to_string(sizes.size()) + " sizes)");
  }
  for (int l = 0; l < model.network.layer_count(); ++l) {
    const std::string where = "weights[" + std::to_string(l) + "]";
    const json& layer = weights[static_cast<std::size_t>(l)];
    if (!layer.is_object()) fail(where + " is not an object");
    const json& w = member(layer, "w", where);
    auto target = model.network.weights(l);
    if (!w.is_array() || w.size() != static_cast<std::size_t>(target.rows())) {
      fail(where + ".w must have " + std::to_string(target.rows()) + " rows (layer " +
           std::to_string(l) + " is " + std::to_string(target.cols()) + " -> " +
           std::to_string(target.rows()) + ")");
    }
    for (Eigen::Index i = 0; i < target.rows(); ++i) {
      target.row(i) = number_vector(w[static_cast<std::size_t>(i)],
                                    static_cast<std::size_t>(target.cols()),
                                    where + ".w[" + std::to_string(i) + "]")
                          .transpose();
    }
    model.network.bias(l) = number_vector(member(layer, "b", where),
                                          static_cast<std::size_t>(target.rows()), where + ".b");
  }
  const json& training = member(doc, "training", "model");
  if (!training.is_object()) fail("training is not an object");
  model.training = training;

  try {
    model.validate();
  } catch (const std::invalid_argument& e) {
    fail(std::string("inconsistent model: ") + e.what());
  }
  if (!expected_features.empty()) {
    bool same = expected_features.size() == model.feature_names.size();
    for (std::size_t i = 0; same && i < expected_features.size(); ++i) {
      same = expected_features[i] == model.feature_names[i];
    }
    if (!same) {
      std::string expected;
      for (const auto name : expected_features) expected += (expected.empty() ? "" : ",") + std::string(name);
      std::string stored;
      for (const auto& name : model.feature_names) stored += (stored.empty() ? "" : ",") + name;
      fail("features do not match: the model has " + std::to_string(model.feature_names.size()) +
           " [" + stored + "], the caller expects " + std::to_string(expected_features.size()) +
           " [" + expected + "]");
    }
  }
  return model;
}

void save_model(const PolicyModel& model, const std::filesystem::path& path) {
  write_file_atomically(path, model_to_text(model));
}

PolicyModel load_model(const std::filesystem::path& path,
                       std::span<const std::string_view> expected_features) {
  const std::string prefix = "policy model '" + path.string() + "': ";
  std::error_code ec;
  const auto size = std::filesystem::file_size(path, ec);
  if (ec) throw std::runtime_error(prefix + "cannot read (" + ec.message() + ")");
  if (size > kMaxModelFileBytes) {
    throw std::runtime_error(prefix + "file too large (" + std::to_string(size) +
                             " bytes, at most " + std::to_string(kMaxModelFileBytes) + ")");
  }
  std::ifstream in(path, std::ios::binary);
  if (!in) throw std::runtime_error(prefix + "cannot open");
  std::ostringstream buffer;
  buffer << in.rdbuf();
  if (!in && !in.eof()) throw std::runtime_error(prefix + "cannot read");
  const std::string text = buffer.str();
  if (text.empty()) throw std::runtime_error(prefix + "empty file");
  json doc;
  try {
    doc = json::parse(text);
  } catch (const json::parse_error& e) {
    if (e.byte > text.size()) {
      throw std::runtime_error(prefix + "truncated: the JSON ends early after " +
                               std::to_string(text.size()) + " bytes");
    }
    throw std::runtime_error(prefix + "corrupt: not valid JSON (" + e.what() + ")");
  } catch (const json::exception& e) {
    throw std::runtime_error(prefix + "corrupt: not valid JSON (" + e.what() + ")");
  }
  try {
    return model_from_json(doc, expected_features);
  } catch (const std::runtime_error& e) {
    throw std::runtime_error(prefix + e.what());
  } catch (const json::exception& e) {
    throw std::runtime_error(prefix + "corrupt: " + e.what());
  }
}

}  // namespace uslc
