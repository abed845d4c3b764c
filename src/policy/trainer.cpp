#include "uslc/policy/trainer.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <limits>
#include <numeric>
#include <random>
#include <stdexcept>
#include <string>

#include "uslc/policy/features.hpp"
#include "uslc/policy/policy.hpp"

namespace uslc {
namespace {

using Eigen::Index;
using Eigen::MatrixXd;
using Eigen::VectorXd;

constexpr Index kEvalChunk = 4096;  // columns per forward pass when evaluating a whole split

//! Uniform index in [0, n) from 64 random bits by modulo (its bias, below n / 2^64, is far from
//! measurable). Unlike std::uniform_int_distribution it is the same on every standard library,
//! so a seed means the same split and order everywhere.
std::size_t bounded(std::mt19937_64& engine, std::size_t n) {
  return static_cast<std::size_t>(engine() % n);
}

void shuffle(std::vector<Index>& v, std::mt19937_64& engine) {
  for (std::size_t i = v.size(); i > 1; --i) std::swap(v[i - 1], v[bounded(engine, i)]);
}

//! Activations of one batch: a[0] is the input (inputs x batch), a[l+1] the output of layer l.
struct Workspace {
  std::vector<MatrixXd> a;
  MatrixXd d;       // dLoss/dz of the current layer
  MatrixXd d_prev;  // of the layer below
  MatrixXd dpred;   // dLoss/d(output)
};

void forward_batch(const Mlp& net, Workspace& ws) {
  const int layers = net.layer_count();
  ws.a.resize(static_cast<std::size_t>(layers) + 1);
  for (int l = 0; l < layers; ++l) {
    const auto lu = static_cast<std::size_t>(l);
    ws.a[lu + 1].noalias() = net.weights(l) * ws.a[lu];
    ws.a[lu + 1].colwise() += net.bias(l);
    if (l + 1 < layers) {
      MatrixXd& h = ws.a[lu + 1];
      tanh_in_place(std::span<double>(h.data(), static_cast<std::size_t>(h.size())));
    }
  }
}

//! Mean objective over all entries and its derivative with respect to pred.
template <class Target>
double objective(const MatrixXd& pred, const Target& y, TrainingLoss loss, double delta,
                 MatrixXd& dpred) {
  const double count = static_cast<double>(pred.size());
  dpred = pred - y;
  if (loss == TrainingLoss::mse) {
    const double sum = dpred.squaredNorm();
    dpred *= 2.0 / count;
    return sum / count;
  }
  double sum = 0.0;
  for (Index j = 0; j < dpred.cols(); ++j) {
    for (Index i = 0; i < dpred.rows(); ++i) {
      const double r = dpred(i, j);
      const double abs_r = std::abs(r);
      if (abs_r <= delta) {
        sum += r * r;
        dpred(i, j) = 2.0 * r / count;
      } else {
        sum += delta * (2.0 * abs_r - delta);
        dpred(i, j) = (r > 0.0 ? 2.0 * delta : -2.0 * delta) / count;
      }
    }
  }
  return sum / count;
}

//! Backpropagation of ws.dpred through the activations of the last forward_batch.
void backward(const Mlp& net, Workspace& ws, VectorXd& gradient) {
  ws.d = ws.dpred;
  for (int l = net.layer_count() - 1; l >= 0; --l) {
    const auto lu = static_cast<std::size_t>(l);
    const auto w = net.weights(l);
    Eigen::Map<MatrixXd> gw(gradient.data() + net.weights_offset(l), w.rows(), w.cols());
    Eigen::Map<VectorXd> gb(gradient.data() + net.bias_offset(l), w.rows());
    gw.noalias() = ws.d * ws.a[lu].transpose();
    gb = ws.d.rowwise().sum();
    if (l > 0) {
      ws.d_prev.noalias() = w.transpose() * ws.d;
      ws.d_prev.array() *= 1.0 - ws.a[lu].array().square();  // tanh' = 1 - tanh^2
      std::swap(ws.d, ws.d_prev);
    }
  }
}

//! The objective and the MSE of net on normalised columns (x, y), in chunks.
struct SplitLoss {
  double objective = 0.0;
  double mse = 0.0;
};

SplitLoss evaluate_split(const Mlp& net, const MatrixXd& x, const MatrixXd& y, TrainingLoss loss,
                         double delta, Workspace& ws) {
  SplitLoss sum;
  for (Index start = 0; start < x.cols(); start += kEvalChunk) {
    const Index n = std::min(kEvalChunk, x.cols() - start);
    ws.a.resize(static_cast<std::size_t>(net.layer_count()) + 1);
    ws.a[0] = x.middleCols(start, n);
    forward_batch(net, ws);
    const auto target = y.middleCols(start, n);
    const double weight = static_cast<double>(ws.a.back().size());
    sum.objective += objective(ws.a.back(), target, loss, delta, ws.dpred) * weight;
    sum.mse += (ws.a.back() - target).squaredNorm();
  }
  const double count = static_cast<double>(y.size());
  return {sum.objective / count, sum.mse / count};
}

void require_finite(const MatrixXd& m, const char* name) {
  for (Index j = 0; j < m.cols(); ++j) {
    for (Index i = 0; i < m.rows(); ++i) {
      if (!std::isfinite(m(i, j))) {
        throw std::invalid_argument(std::string("train_policy: ") + name + "(" + std::to_string(i) +
                                    ", " + std::to_string(j) + ") is not finite");
      }
    }
  }
}

std::vector<std::string> default_names(std::size_t n, const char* prefix) {
  std::vector<std::string> names;
  for (std::size_t i = 0; i < n; ++i) names.push_back(prefix + std::to_string(i));
  return names;
}

MatrixXd normalised_columns(const MatrixXd& rows, const VectorXd& mean, const VectorXd& sd) {
  return ((rows.rowwise() - mean.transpose()).array().rowwise() / sd.transpose().array())
      .matrix()
      .transpose();
}

double round6(double x) {
  if (!std::isfinite(x)) return x;
  char buffer[32];
  std::snprintf(buffer, sizeof buffer, "%.6g", x);
  return std::strtod(buffer, nullptr);
}

}  // namespace

std::string_view to_string(TrainingLoss loss) noexcept {
  return loss == TrainingLoss::mse ? "mse" : "huber";
}

void TrainerOptions::validate() const {
  const auto bad = [](const std::string& what) {
    throw std::invalid_argument("TrainerOptions: " + what);
  };
  for (std::size_t i = 0; i < hidden_layers.size(); ++i) {
    if (hidden_layers[i] < 1 || hidden_layers[i] > 65536) {
      bad("hidden_layers[" + std::to_string(i) + "] = " + std::to_string(hidden_layers[i]) +
          " is not in [1, 65536]");
    }
  }
  // Weights, gradients and two Adam moments are held at once: 32 bytes per parameter.
  double parameters = 0.0;
  double previous = static_cast<double>(kFeatureCount);
  for (const int width : hidden_layers) {
    parameters += (previous + 1.0) * width;
    previous = width;
  }
  parameters += (previous + 1.0) * 3.0;
  if (parameters > static_cast<double>(kMaxTrainableParameters)) {
    bad("hidden_layers give " + std::to_string(static_cast<long long>(parameters)) +
        " parameters, more than " + std::to_string(kMaxTrainableParameters));
  }
  if (max_epochs < 1) bad("max_epochs = " + std::to_string(max_epochs) + " must be >= 1");
  if (batch_size < 1) bad("batch_size = " + std::to_string(batch_size) + " must be >= 1");
  if (!(learning_rate > 0.0) || !std::isfinite(learning_rate)) {
    bad("learning_rate = " + std::to_string(learning_rate) + " must be finite and > 0");
  }
  if (!(beta1 >= 0.0 && beta1 < 1.0)) bad("beta1 = " + std::to_string(beta1) + " must be in [0, 1)");
  if (!(beta2 >= 0.0 && beta2 < 1.0)) bad("beta2 = " + std::to_string(beta2) + " must be in [0, 1)");
  if (!(epsilon > 0.0) || !std::isfinite(epsilon)) bad("epsilon = " + std::to_string(epsilon) + " must be finite and > 0");
  if (!(weight_decay >= 0.0) || !std::isfinite(weight_decay)) {
    bad("weight_decay = " + std::to_string(weight_decay) + " must be finite and >= 0");
  }
  if (!(huber_delta > 0.0) || !std::isfinite(huber_delta)) {
    bad("huber_delta = " + std::to_string(huber_delta) + " must be finite and > 0");
  }
  if (!(validation_fraction >= 0.0 && validation_fraction < 1.0)) {
    bad("validation_fraction = " + std::to_string(validation_fraction) + " must be in [0, 1)");
  }
  if (patience < 1) bad("patience = " + std::to_string(patience) + " must be >= 1");
  if (!(min_improvement >= 0.0 && min_improvement < 1.0)) {
    bad("min_improvement = " + std::to_string(min_improvement) + " must be in [0, 1)");
  }
  if (!(limit_quantile >= 0.0 && limit_quantile <= 1.0)) {
    bad("limit_quantile = " + std::to_string(limit_quantile) + " must be in [0, 1]");
  }
  if (!metadata.is_object()) bad("metadata must be a JSON object");
}

double loss_and_gradient(const Mlp& net, const MatrixXd& x, const MatrixXd& y, TrainingLoss loss,
                         double huber_delta, VectorXd& gradient) {
  if (x.rows() != y.rows() || x.cols() != net.input_size() || y.cols() != net.output_size()) {
    throw std::invalid_argument("loss_and_gradient: x and y do not fit the network");
  }
  Workspace ws;
  ws.a.resize(static_cast<std::size_t>(net.layer_count()) + 1);
  ws.a[0] = x.transpose();
  forward_batch(net, ws);
  const double value = objective(ws.a.back(), y.transpose(), loss, huber_delta, ws.dpred);
  gradient = VectorXd::Zero(net.parameter_count());
  backward(net, ws, gradient);
  return value;
}

Eigen::MatrixXd predict_rows(const PolicyModel& model, const MatrixXd& x, bool apply_limits) {
  model.validate();
  if (x.cols() != model.network.input_size()) {
    throw std::invalid_argument("predict_rows: x has " + std::to_string(x.cols()) +
                                " columns, the model " +
                                std::to_string(model.network.input_size()) + " inputs");
  }
  const Normalisation& n = model.normalisation;
  const MatrixXd xc = normalised_columns(x, n.input_mean, n.input_std);
  MatrixXd out(model.network.output_size(), x.rows());  // one column per row of x
  Workspace ws;
  for (Index start = 0; start < xc.cols(); start += kEvalChunk) {
    const Index count = std::min(kEvalChunk, xc.cols() - start);
    ws.a.resize(static_cast<std::size_t>(model.network.layer_count()) + 1);
    ws.a[0] = xc.middleCols(start, count);
    forward_batch(model.network, ws);
    out.middleCols(start, count) =
        ((ws.a.back().array().colwise() * n.output_std.array()).colwise() + n.output_mean.array())
            .matrix();
  }
  if (apply_limits) {
    const std::span<const double> max_abs(model.limits.max_abs.data(),
                                          static_cast<std::size_t>(model.limits.max_abs.size()));
    for (Index i = 0; i < out.cols(); ++i) {
      limit_output(std::span<double>(out.col(i).data(), static_cast<std::size_t>(out.rows())),
                   max_abs, model.limits.max_norm);
    }
  }
  return out.transpose();
}

TrainingResult train_policy(const MatrixXd& x, const MatrixXd& y, const TrainerOptions& options) {
  options.validate();
  if (x.rows() < 2 || x.rows() != y.rows() || x.cols() < 1 || y.cols() < 1) {
    throw std::invalid_argument("train_policy: need >= 2 rows, as many in y, and >= 1 column each"
                                " (x is " + std::to_string(x.rows()) + "x" +
                                std::to_string(x.cols()) + ", y " + std::to_string(y.rows()) +
                                "x" + std::to_string(y.cols()) + ")");
  }
  require_finite(x, "x");
  require_finite(y, "y");
  // Rows that are all alike, or labels that never change, leave nothing to learn: the network
  // would only reproduce the mean, and the normalisation would divide by a zero spread.
  const auto constant = [](const MatrixXd& m) {
    return ((m.rowwise() - m.row(0)).cwiseAbs().maxCoeff()) == 0.0;
  };
  if (constant(x))
    throw std::invalid_argument("train_policy: every row of x is the same: nothing to learn from");
  if (constant(y))
    throw std::invalid_argument("train_policy: every label row is the same: nothing to learn");
  const auto t_start = std::chrono::steady_clock::now();
  const auto elapsed = [&] {
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - t_start).count();
  };

  // Names first: a mismatch should fail before any work.
  PolicyModel model;
  model.label_space = options.label_space;
  model.feature_names = options.feature_names;
  if (model.feature_names.empty()) {
    if (x.cols() == kFeatureCount) {
      for (const auto name : uslc::feature_names()) model.feature_names.emplace_back(name);
    } else {
      model.feature_names = default_names(static_cast<std::size_t>(x.cols()), "x");
    }
  }
  model.output_names = options.output_names;
  if (model.output_names.empty()) {
    if (y.cols() == kPolicyOutputCount) {
      model.output_names = options.label_space == LabelSpace::log_gain
                               ? std::vector<std::string>{"d_log_kp", "d_log_ki", "d_log_kd"}
                               : std::vector<std::string>{"d_kp", "d_ki", "d_kd"};
    } else {
      model.output_names = default_names(static_cast<std::size_t>(y.cols()), "y");
    }
  }
  if (model.feature_names.size() != static_cast<std::size_t>(x.cols()) ||
      model.output_names.size() != static_cast<std::size_t>(y.cols())) {
    throw std::invalid_argument("train_policy: " + std::to_string(model.feature_names.size()) +
                                " feature and " + std::to_string(model.output_names.size()) +
                                " output names for " + std::to_string(x.cols()) + " and " +
                                std::to_string(y.cols()) + " columns");
  }

  // Seeded split.
  std::mt19937_64 engine(options.seed);
  const Index rows = x.rows();
  std::vector<Index> perm(static_cast<std::size_t>(rows));
  std::iota(perm.begin(), perm.end(), Index{0});
  shuffle(perm, engine);
  Index n_val = 0;
  if (options.validation_fraction > 0.0) {
    n_val = std::clamp<Index>(
        static_cast<Index>(std::llround(options.validation_fraction * static_cast<double>(rows))),
        1, rows - 1);
  }
  const Index n_train = rows - n_val;
  MatrixXd x_train(n_train, x.cols()), y_train(n_train, y.cols());
  MatrixXd x_val(n_val, x.cols()), y_val(n_val, y.cols());
  for (Index i = 0; i < n_val; ++i) {
    x_val.row(i) = x.row(perm[static_cast<std::size_t>(i)]);
    y_val.row(i) = y.row(perm[static_cast<std::size_t>(i)]);
  }
  for (Index i = 0; i < n_train; ++i) {
    x_train.row(i) = x.row(perm[static_cast<std::size_t>(n_val + i)]);
    y_train.row(i) = y.row(perm[static_cast<std::size_t>(n_val + i)]);
  }

  // Normalisation and limits from the training rows only (no validation leakage).
  model.normalisation = Normalisation::from_data(x_train, y_train);
  model.limits = OutputLimits::from_labels(y_train, options.limit_quantile);
  const Normalisation& norm = model.normalisation;
  const MatrixXd xt = normalised_columns(x_train, norm.input_mean, norm.input_std);
  const MatrixXd yt = normalised_columns(y_train, norm.output_mean, norm.output_std);
  const MatrixXd xv = normalised_columns(x_val, norm.input_mean, norm.input_std);
  const MatrixXd yv = normalised_columns(y_val, norm.output_mean, norm.output_std);

  std::vector<int> sizes{static_cast<int>(x.cols())};
  sizes.insert(sizes.end(), options.hidden_layers.begin(), options.hidden_layers.end());
  sizes.push_back(static_cast<int>(y.cols()));
  Mlp net = Mlp::glorot_uniform(sizes, engine());

  // Adam state; decay applies to weights, not biases.
  const Index p = net.parameter_count();
  VectorXd m = VectorXd::Zero(p), v = VectorXd::Zero(p), gradient = VectorXd::Zero(p);
  VectorXd decay_mask = VectorXd::Zero(p);
  for (int l = 0; l < net.layer_count(); ++l) {
    decay_mask.segment(net.weights_offset(l), net.bias_offset(l) - net.weights_offset(l)).setOnes();
  }
  double beta1_t = 1.0, beta2_t = 1.0;

  TrainingResult result;
  result.train_rows = static_cast<int>(n_train);
  result.validation_rows = static_cast<int>(n_val);
  VectorXd best = net.parameters();
  double best_loss = std::numeric_limits<double>::infinity();
  double best_mse = std::numeric_limits<double>::quiet_NaN();
  int best_epoch = 0;

  Workspace ws, eval_ws;
  std::vector<Index> order(static_cast<std::size_t>(n_train));
  std::iota(order.begin(), order.end(), Index{0});
  const Index batch = std::min<Index>(options.batch_size, n_train);
  MatrixXd yb;
  for (int epoch = 1; epoch <= options.max_epochs; ++epoch) {
    shuffle(order, engine);
    double loss_sum = 0.0;
    for (Index start = 0; start < n_train; start += batch) {
      const Index count = std::min(batch, n_train - start);
      ws.a.resize(sizes.size());
      ws.a[0].resize(xt.rows(), count);
      yb.resize(yt.rows(), count);
      for (Index j = 0; j < count; ++j) {
        const Index row = order[static_cast<std::size_t>(start + j)];
        ws.a[0].col(j) = xt.col(row);
        yb.col(j) = yt.col(row);
      }
      forward_batch(net, ws);
      loss_sum += objective(ws.a.back(), yb, options.loss, options.huber_delta, ws.dpred) *
                  static_cast<double>(count);
      backward(net, ws, gradient);

      beta1_t *= options.beta1;
      beta2_t *= options.beta2;
      m = options.beta1 * m + (1.0 - options.beta1) * gradient;
      v = options.beta2 * v + (1.0 - options.beta2) * gradient.cwiseAbs2();
      auto params = net.mutable_parameters();
      params.array() -= options.learning_rate *
                        ((m.array() / (1.0 - beta1_t)) /
                             ((v.array() / (1.0 - beta2_t)).sqrt() + options.epsilon) +
                         options.weight_decay * decay_mask.array() * params.array());
    }
    EpochProgress progress;
    progress.epoch = epoch;
    progress.train_loss = loss_sum / static_cast<double>(n_train);
    if (n_val > 0) {
      const SplitLoss val = evaluate_split(net, xv, yv, options.loss, options.huber_delta, eval_ws);
      progress.validation_loss = val.objective;
      progress.validation_mse = val.mse;
    }
    progress.elapsed = elapsed();
    result.curve.push_back(progress);
    if (options.on_epoch) options.on_epoch(progress);

    const double watched = n_val > 0 ? progress.validation_loss : progress.train_loss;
    if (!std::isfinite(watched)) break;  // diverged: keep the best weights so far
    if (watched < best_loss * (1.0 - options.min_improvement) || best_epoch == 0) {
      best_loss = watched;
      best_mse = progress.validation_mse;
      best_epoch = epoch;
      best = net.parameters();
    } else if (epoch - best_epoch >= options.patience) {
      result.stopped_early = epoch < options.max_epochs;
      break;
    }
  }

  net.set_parameters(best);
  model.network = std::move(net);
  round_model(model, 9);
  result.best_epoch = best_epoch;
  result.best_validation_loss = best_loss;
  result.best_validation_mse = best_mse;
  result.wall_time = elapsed();

  nlohmann::json training = options.metadata;
  nlohmann::json curve_train = nlohmann::json::array(), curve_val = nlohmann::json::array();
  for (const auto& e : result.curve) {
    curve_train.push_back(round6(e.train_loss));
    curve_val.push_back(round6(e.validation_loss));
  }
  training["trainer"] = "uslc minibatch Adam";
  training["seed"] = options.seed;
  training["rows"] = rows;
  training["train_rows"] = n_train;
  training["validation_rows"] = n_val;
  training["validation_fraction"] = options.validation_fraction;
  training["loss"] = to_string(options.loss);
  if (options.loss == TrainingLoss::huber) training["huber_delta"] = options.huber_delta;
  training["optimizer"] = {{"name", "adam"},
                           {"learning_rate", options.learning_rate},
                           {"beta1", options.beta1},
                           {"beta2", options.beta2},
                           {"epsilon", options.epsilon},
                           {"weight_decay", options.weight_decay}};
  training["batch_size"] = options.batch_size;
  training["max_epochs"] = options.max_epochs;
  training["patience"] = options.patience;
  training["min_improvement"] = options.min_improvement;
  training["limit_quantile"] = options.limit_quantile;
  training["epochs_run"] = static_cast<int>(result.curve.size());
  training["best_epoch"] = best_epoch;
  training["best_validation_loss"] = best_loss;
  training["best_validation_mse"] = best_mse;
  training["stopped_early"] = result.stopped_early;
  training["wall_time_s"] = round6(result.wall_time);
  training["loss_curve"] = {{"train", std::move(curve_train)},
                            {"validation", std::move(curve_val)}};
  model.training = std::move(training);
  model.validate();
  result.model = std::move(model);
  return result;
}

}  // namespace uslc
