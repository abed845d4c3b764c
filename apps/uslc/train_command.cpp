// uslc train / uslc policy info / uslc policy evaluate: the offline policy network.

#include <fmt/format.h>

#include <cmath>
#include <fstream>
#include <iostream>
#include <map>
#include <memory>
#include <set>
#include <sstream>

#include <unistd.h>

#include "commands.hpp"
#include "uslc/io/files.hpp"
#include "uslc/policy/policy.hpp"
#include "uslc/policy/trainer.hpp"

namespace uslc::cli {
namespace {

//! The columns of a dataset CSV (uslc dataset) that training needs, plus the family of each row.
struct DatasetTable {
  Eigen::MatrixXd features;  //!< rows x kFeatureCount
  Eigen::MatrixXd log_labels;    //!< d ln K
  Eigen::MatrixXd paper_labels;  //!< dK = K* - alpha K
  std::vector<std::string> family;
  std::vector<bool> augmented;
};

std::vector<std::string> split(const std::string& line) {
  std::vector<std::string> out;
  std::string cell;
  std::istringstream in(line);
  while (std::getline(in, cell, ',')) out.push_back(cell);
  if (!line.empty() && line.back() == ',') out.emplace_back();
  return out;
}

DatasetTable read_dataset(const std::string& path, const std::string& only_family,
                          const std::string& exclude_family) {
  std::ifstream in(path);
  if (!in) throw UsageError("--data: cannot read " + path);
  std::string line;
  if (!std::getline(in, line)) throw UsageError(path + ": empty file");
  const std::vector<std::string> header = split(line);
  std::map<std::string, std::size_t> column;
  for (std::size_t i = 0; i < header.size(); ++i) column[header[i]] = i;
  auto index = [&](const std::string& name) {
    const auto it = column.find(name);
    if (it == column.end()) throw UsageError(path + ": no column '" + name + "' (not a uslc dataset?)");
    return it->second;
  };
  std::vector<std::size_t> feature_columns;
  for (std::string_view n : feature_names()) feature_columns.push_back(index(std::string(n)));
  const std::size_t log_columns[3] = {index("dlnk_kp"), index("dlnk_ki"), index("dlnk_kd")};
  const std::size_t paper_columns[3] = {index("dk_kp"), index("dk_ki"), index("dk_kd")};
  const std::size_t family_column = index("family"), augmented_column = index("augmented");

  std::vector<std::array<double, kFeatureCount + 6>> rows;
  DatasetTable t;
  for (std::size_t number = 2; std::getline(in, line); ++number) {
    if (line.empty()) continue;
    const std::vector<std::string> cells = split(line);
    if (cells.size() != header.size())
      throw UsageError(fmt::format("{}:{}: {} fields, the header has {}", path, number, cells.size(), header.size()));
    const std::string& fam = cells[family_column];
    if (!only_family.empty() && fam != only_family) continue;
    if (!exclude_family.empty() && fam == exclude_family) continue;
    std::array<double, kFeatureCount + 6> v{};
    auto parse = [&](std::size_t c) {
      try {
        std::size_t used = 0;
        const double x = std::stod(cells[c], &used);
        if (used != cells[c].size()) throw std::invalid_argument("trailing");
        return x;
      } catch (const std::exception&) {
        throw UsageError(fmt::format("{}:{}: column {} is not a number: '{}'", path, number, header[c], cells[c]));
      }
    };
    for (int f = 0; f < kFeatureCount; ++f) v[f] = parse(feature_columns[f]);
    for (int k = 0; k < 3; ++k) v[kFeatureCount + k] = parse(log_columns[k]);
    for (int k = 0; k < 3; ++k) v[kFeatureCount + 3 + k] = parse(paper_columns[k]);
    rows.push_back(v);
    t.family.push_back(fam);
    t.augmented.push_back(cells[augmented_column] == "1" || cells[augmented_column] == "true");
  }
  const auto n = static_cast<Eigen::Index>(rows.size());
  t.features.resize(n, kFeatureCount);
  t.log_labels.resize(n, 3);
  t.paper_labels.resize(n, 3);
  for (Eigen::Index i = 0; i < n; ++i) {
    for (int f = 0; f < kFeatureCount; ++f) t.features(i, f) = rows[i][f];
    for (int k = 0; k < 3; ++k) {
      t.log_labels(i, k) = rows[i][kFeatureCount + k];
      t.paper_labels(i, k) = rows[i][kFeatureCount + 3 + k];
    }
  }
  return t;
}

struct TrainOptions {
  std::string data, out, labels = "log_gain", hidden = "64,64", exclude_family;
  int epochs = 300;
  std::uint64_t seed = 1;
  bool json = false;
};

int run_train(const TrainOptions& o) {
  const auto space = parse_label_space(o.labels);
  if (!space) throw UsageError("--labels: expected log_gain or paper_delta, got '" + o.labels + "'");
  refuse_overlapping_files({{"--out", o.out}}, {{"--data", o.data}});
  check_output_file(o.out, "--out");
  const DatasetTable t = read_dataset(o.data, "", o.exclude_family);
  if (t.features.rows() < 10) throw UsageError("--data: fewer than 10 rows to train on");
  TrainerOptions options;
  options.max_epochs = o.epochs;
  options.seed = o.seed;
  options.label_space = *space;
  options.hidden_layers.clear();
  for (double w : parse_number_list(o.hidden, "--hidden")) {
    if (w < 1 || w != std::floor(w)) throw UsageError("--hidden: widths must be positive integers");
    options.hidden_layers.push_back(static_cast<int>(w));
  }
  std::set<std::string> families(t.family.begin(), t.family.end());
  options.metadata = {{"dataset", o.data},
                      {"rows", t.features.rows()},
                      {"plant_families", std::vector<std::string>(families.begin(), families.end())},
                      {"excluded_family", o.exclude_family}};
  // A live line on a terminal; every 25th epoch on its own line in logs.
  const bool terminal = ::isatty(2) != 0;
  options.on_epoch = [terminal](const EpochProgress& p) {
    if (!terminal && p.epoch % 25 != 0 && p.epoch != 1) return;
    std::cerr << fmt::format("{}epoch {:4d}  train {:.5f}  validation {:.5f}  {:.1f} s{}",
                             terminal ? "\r" : "", p.epoch, p.train_loss, p.validation_loss,
                             p.elapsed, terminal ? "" : "\n")
              << std::flush;
  };
  const TrainingResult r = train_policy(
      t.features, *space == LabelSpace::log_gain ? t.log_labels : t.paper_labels, options);
  if (terminal) std::cerr << "\n";
  save_model(r.model, o.out);
  const nlohmann::json summary = {{"model", o.out},
                                  {"rows", t.features.rows()},
                                  {"train_rows", r.train_rows},
                                  {"validation_rows", r.validation_rows},
                                  {"epochs", r.curve.size()},
                                  {"best_epoch", r.best_epoch},
                                  {"best_validation_loss", r.best_validation_loss},
                                  {"stopped_early", r.stopped_early},
                                  {"wall_time", r.wall_time}};
  if (o.json) {
    std::cout << summary.dump(2) << "\n";
  } else {
    std::cout << fmt::format("trained {} on {} rows: best epoch {} of {}, validation loss {:.5f}, {:.1f} s\n",
                             o.out, t.features.rows(), r.best_epoch, r.curve.size(),
                             r.best_validation_loss, r.wall_time);
  }
  return 0;
}

int run_info(const std::string& path, bool json) {
  const Policy policy = Policy::load(path);
  std::vector<std::string> features(policy.feature_names().begin(), policy.feature_names().end());
  const nlohmann::json info = {{"architecture", {{"layers", policy.layer_sizes()}, {"activation", policy.activation()}}},
                               {"features", features},
                               {"outputs", policy.output_names()},
                               {"label_space", to_string(policy.label_space())},
                               {"validation_loss", policy.validation_loss() ? nlohmann::json(*policy.validation_loss()) : nlohmann::json()},
                               {"training", policy.training_metadata()}};
  if (json) {
    std::cout << info.dump(2) << "\n";
    return 0;
  }
  std::cout << "model        " << path << "\n";
  std::cout << "architecture " << info["architecture"]["layers"].dump() << " " << policy.activation() << "\n";
  std::cout << "label space  " << to_string(policy.label_space()) << "\n";
  std::cout << "features     ";
  for (const auto& f : features) std::cout << f << " ";
  std::cout << "\noutputs      " << info["outputs"].dump() << "\n";
  std::cout << "validation   " << info["validation_loss"].dump() << "\n";
  std::cout << "training     " << policy.training_metadata().dump() << "\n";
  return 0;
}

//! Sign agreement of predicted and expert updates, per gain, on a dataset (or one family).
int run_evaluate(const std::string& model_path, const std::string& data, const std::string& family,
                 double dead_zone, bool json) {
  const Policy policy = Policy::load(model_path);
  const DatasetTable t = read_dataset(data, family, "");
  if (t.features.rows() == 0) throw UsageError("no rows" + (family.empty() ? std::string() : " of family " + family));
  const Eigen::MatrixXd& labels = policy.label_space() == LabelSpace::log_gain ? t.log_labels : t.paper_labels;
  const Eigen::MatrixXd predicted = predict_rows(policy.model(), t.features, true);
  std::array<int, 3> agree{}, counted{};
  double squared = 0.0;
  for (Eigen::Index i = 0; i < labels.rows(); ++i) {
    for (int k = 0; k < 3; ++k) {
      squared += std::pow(predicted(i, k) - labels(i, k), 2);
      if (std::abs(labels(i, k)) < dead_zone) continue;  // K* itself: no sign to agree with
      ++counted[k];
      if ((predicted(i, k) > 0) == (labels(i, k) > 0)) ++agree[k];
    }
  }
  const double mse = squared / (3.0 * labels.rows());
  auto share = [&](int k) { return counted[k] ? double(agree[k]) / counted[k] : std::nan(""); };
  const nlohmann::json out = {{"rows", labels.rows()},
                              {"family", family},
                              {"sign_agreement", {{"kp", share(0)}, {"ki", share(1)}, {"kd", share(2)}}},
                              {"mse", mse},
                              {"dead_zone", dead_zone}};
  if (json) std::cout << out.dump(2) << "\n";
  else
    std::cout << fmt::format("{} rows{}: sign agreement Kp {:.1f}% Ki {:.1f}% Kd {:.1f}%, MSE {:.4g}\n",
                             labels.rows(), family.empty() ? "" : " of " + family, 100 * share(0),
                             100 * share(1), 100 * share(2), mse);
  return 0;
}

}  // namespace

Action add_train_command(CLI::App& app) {
  auto o = std::make_shared<TrainOptions>();
  CLI::App* cmd = app.add_subcommand("train", "Train the policy network on a dataset");
  cmd->add_option("--data", o->data, "Dataset CSV from uslc dataset")->required();
  cmd->add_option("--out", o->out, "Model file to write")->required();
  cmd->add_option("--epochs", o->epochs, "Maximum epochs")->check(CLI::PositiveNumber);
  cmd->add_option("--seed", o->seed, "Seed of the split, initialisation and shuffling");
  cmd->add_option("--labels", o->labels, "log_gain | paper_delta");
  cmd->add_option("--hidden", o->hidden, "Hidden layer widths, e.g. 64,64");
  cmd->add_option("--exclude-family", o->exclude_family, "Leave this plant family out");
  cmd->add_flag("--json", o->json, "Print a JSON summary");
  return [o] { return run_train(*o); };
}

Action add_policy_command(CLI::App& app) {
  CLI::App* cmd = app.add_subcommand("policy", "Inspect or evaluate a policy model");
  cmd->require_subcommand(1);
  auto model = std::make_shared<std::string>();
  auto json = std::make_shared<bool>(false);
  CLI::App* info = cmd->add_subcommand("info", "Architecture, features, training metadata");
  info->add_option("model", *model, "Model file")->required();
  info->add_flag("--json", *json, "Print JSON");
  auto data = std::make_shared<std::string>();
  auto family = std::make_shared<std::string>();
  auto dead_zone = std::make_shared<double>(0.05);
  auto eval_model = std::make_shared<std::string>();
  auto eval_json = std::make_shared<bool>(false);
  CLI::App* evaluate = cmd->add_subcommand("evaluate", "Sign agreement with the expert on a dataset");
  evaluate->add_option("model", *eval_model, "Model file")->required();
  evaluate->add_option("--data", *data, "Dataset CSV")->required();
  evaluate->add_option("--family", *family, "Only rows of this plant family");
  evaluate->add_option("--dead-zone", *dead_zone, "Labels smaller than this have no sign");
  evaluate->add_flag("--json", *eval_json, "Print JSON");
  return [=] {
    if (info->parsed()) return run_info(*model, *json);
    return run_evaluate(*eval_model, *data, *family, *dead_zone, *eval_json);
  };
}

}  // namespace uslc::cli
