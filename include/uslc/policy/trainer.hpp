#pragma once
//! Offline training of the policy network: minibatch Adam on normalised data, seeded split,
//! initialisation and shuffling, early stopping on the validation loss. Deterministic: the same
//! data, options and seed give bit-identical weights (single-threaded Eigen products).

#include <Eigen/Core>
#include <cstdint>
#include <functional>
#include <limits>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "uslc/policy/mlp.hpp"
#include "uslc/policy/model_file.hpp"

namespace uslc {

enum class TrainingLoss {
  mse,   //!< mean of r^2 over rows and outputs (r = residual in normalised label units)
  huber  //!< mean of r^2 for |r| <= delta, delta (2|r| - delta) beyond: equals mse near 0
};

std::string_view to_string(TrainingLoss loss) noexcept;

//! One line of the loss curve.
struct EpochProgress {
  int epoch = 0;                 //!< 1-based
  double train_loss = 0.0;       //!< the training objective, mean over this epoch's minibatches
  //! The training objective on the validation rows (NaN without any): early stopping watches it
  double validation_loss = std::numeric_limits<double>::quiet_NaN();
  //! MSE on the normalised validation labels (NaN without any); equals validation_loss for mse
  double validation_mse = std::numeric_limits<double>::quiet_NaN();
  double elapsed = 0.0;          //!< [s] since training started
};

//! The largest network train_policy builds (weights and biases); validate() refuses more.
inline constexpr long long kMaxTrainableParameters = 16'000'000;

struct TrainerOptions {
  //! Widths between the inputs and the outputs: each in [1, 65536], at most
  //! kMaxTrainableParameters parameters in all.
  std::vector<int> hidden_layers{64, 64};
  int max_epochs = 300;                    //!< upper bound on passes over the training rows
  int batch_size = 64;                     //!< rows per Adam step (the last one may be smaller)
  double learning_rate = 1e-3;             //!< Adam step size
  double beta1 = 0.9;                      //!< Adam first-moment decay
  double beta2 = 0.999;                    //!< Adam second-moment decay
  double epsilon = 1e-8;                   //!< Adam denominator guard
  //! Decoupled weight decay (AdamW): w -= learning_rate * weight_decay * w each step, on the
  //! weights only (not the biases). 0 disables it.
  double weight_decay = 0.0;
  TrainingLoss loss = TrainingLoss::huber;  //!< Huber by measurement: docs/POLICY.md
  double huber_delta = 1.0;          //!< Huber threshold [normalised label units]
  double validation_fraction = 0.2;  //!< share of rows held out (seeded); 0 uses the train loss
  int patience = 30;                 //!< stop after this many epochs without a better epoch
  //! An epoch is better if its validation loss is below best * (1 - min_improvement).
  double min_improvement = 1e-4;
  std::uint64_t seed = 1;         //!< one std::mt19937_64 for split, init and shuffling
  double limit_quantile = 0.99;   //!< output limits from this quantile of the training labels
  //! Feature names; empty: uslc::feature_names() for 12 columns, else x0, x1, ...
  std::vector<std::string> feature_names;
  //! Output names; empty: d_log_kp, d_log_ki, d_log_kd (log_gain) or d_kp, d_ki, d_kd
  //! (paper_delta) for 3 columns, else y0, y1, ...
  std::vector<std::string> output_names;
  LabelSpace label_space = LabelSpace::log_gain;
  //! Copied into the model's training object (plant families, dataset file...), beside the
  //! trainer's own keys.
  nlohmann::json metadata = nlohmann::json::object();
  //! Called after each epoch (progress display, logging).
  std::function<void(const EpochProgress&)> on_epoch;

  //! Throws std::invalid_argument naming the bad value.
  void validate() const;
};

struct TrainingResult {
  //! Best-validation weights (rounded to 9 digits: file and memory agree exactly), normalisation
  //! and limits from the training rows, names, label space, metadata.
  PolicyModel model;
  std::vector<EpochProgress> curve;   //!< one entry per epoch run
  int best_epoch = 0;                 //!< epoch whose weights were kept (1-based)
  //! Its validation objective (its train loss without validation rows)
  double best_validation_loss = 0.0;
  //! Its validation MSE on normalised labels (NaN without validation rows)
  double best_validation_mse = std::numeric_limits<double>::quiet_NaN();
  bool stopped_early = false;         //!< patience ran out before max_epochs
  double wall_time = 0.0;             //!< [s]
  int train_rows = 0;
  int validation_rows = 0;
};

//! Trains a network on x (rows x features) -> y (rows x outputs) in raw units. Throws
//! std::invalid_argument for invalid options, fewer than 2 rows, a row-count mismatch or a
//! non-finite value (naming its row and column).
TrainingResult train_policy(const Eigen::MatrixXd& x, const Eigen::MatrixXd& y,
                            const TrainerOptions& options);

//! The model applied to each row of x (raw units): normalise, forward, de-normalise and, if
//! apply_limits, the limiting protection. Rows x outputs. For evaluation; allocates.
Eigen::MatrixXd predict_rows(const PolicyModel& model, const Eigen::MatrixXd& x,
                             bool apply_limits = true);

//! The training objective of net on normalised rows (x, y) and its gradient in the Mlp's flat
//! parameter layout, by backpropagation. Exposed for the gradient check.
double loss_and_gradient(const Mlp& net, const Eigen::MatrixXd& x, const Eigen::MatrixXd& y,
                         TrainingLoss loss, double huber_delta, Eigen::VectorXd& gradient);

}  // namespace uslc
