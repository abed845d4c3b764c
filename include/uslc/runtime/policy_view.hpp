#pragma once
//! The policy network as plain arrays: a view of an MLP's flat parameters (the layout of
//! uslc::Mlp: per layer W column-major, then b; tanh hidden layers, linear output), its
//! normalisation and limiting protection, evaluated without exceptions or allocation and, for
//! a control loop, one layer per call. The host fills it from a model file (runtime/host.hpp),
//! a microcontroller from a generated header (scripts/export-policy-header).

#include <cmath>
#include <cstdint>

namespace uslc::runtime {

inline constexpr int kFeatures = 17;  //!< = uslc::kFeatureCount (checked on the host)
inline constexpr int kOutputs = 3;    //!< (dKp, dKi, dKd)
inline constexpr int kMaxLayers = 8;  //!< weight layers at most

//! What the network's outputs mean (uslc::LabelSpace).
enum class LabelSpace : std::uint8_t {
  log_gain,    //!< d ln K: new K = K exp(step d)
  paper_delta  //!< dK = K* - alpha K: new K = K + step (dK + alpha K - K)
};

template <class Scalar>
struct PolicyView {
  int layer_count = 0;             //!< weight layers
  const int* sizes = nullptr;      //!< layer_count + 1 widths {12, ..., 3}
  const Scalar* parameters = nullptr;  //!< flat, uslc::Mlp layout
  const Scalar* input_mean = nullptr;  //!< kFeatures each
  const Scalar* input_std = nullptr;
  const Scalar* output_mean = nullptr;  //!< kOutputs each
  const Scalar* output_std = nullptr;
  const Scalar* max_abs = nullptr;      //!< kOutputs, limiting protection
  Scalar max_norm = 0;
  LabelSpace labels = LabelSpace::log_gain;

  //! Widest layer (the workspace needs 2 x this many Scalars).
  int widest() const noexcept {
    int w = 0;
    for (int l = 0; l <= layer_count; ++l) w = sizes[l] > w ? sizes[l] : w;
    return w;
  }
  //! Structure and values usable: kFeatures -> 3, widths >= 1, every pointer set, std > 0, limits >= 0,
  //! every value finite (O(parameters): call once at setup).
  bool valid() const noexcept {
    if (layer_count < 1 || layer_count > kMaxLayers || !sizes || !parameters || !input_mean ||
        !input_std || !output_mean || !output_std || !max_abs)
      return false;
    if (sizes[0] != kFeatures || sizes[layer_count] != kOutputs) return false;
    long count = 0;
    for (int l = 0; l < layer_count; ++l) {
      if (sizes[l] < 1 || sizes[l + 1] < 1) return false;
      count += static_cast<long>(sizes[l + 1]) * (sizes[l] + 1);
    }
    for (long i = 0; i < count; ++i)
      if (!std::isfinite(parameters[i])) return false;
    for (int i = 0; i < kFeatures; ++i)
      if (!std::isfinite(input_mean[i]) || !(input_std[i] > 0) || !std::isfinite(input_std[i]))
        return false;
    for (int i = 0; i < kOutputs; ++i)
      if (!std::isfinite(output_mean[i]) || !(output_std[i] > 0) || !std::isfinite(output_std[i]) ||
          !(max_abs[i] >= 0) || !std::isfinite(max_abs[i]))
        return false;
    return max_norm >= 0 && std::isfinite(max_norm);
  }
};

enum class PredictResult : std::uint8_t {
  ok,            //!< the network's output within the limits
  limited,       //!< clamped and/or scaled to max_norm (uslc::PredictStatus::limited)
  invalid_input  //!< a non-finite feature: delta = 0
};

//! One policy query in steps: begin() normalises, step() runs one layer, finish() de-normalises
//! and limits (as uslc::Policy::predict). work: 2 x widest() Scalars owned by the caller.
template <class Scalar>
class PolicyEvaluation {
 public:
  void attach(const PolicyView<Scalar>* view, Scalar* work) noexcept {
    view_ = view;
    work_ = work;
    layer_ = -1;
  }

  //! False (delta will be 0, invalid_input) for a non-finite feature.
  bool begin(const Scalar* features) noexcept {
    const PolicyView<Scalar>& p = *view_;
    invalid_ = false;
    for (int i = 0; i < kFeatures; ++i) {
      if (!std::isfinite(features[i])) invalid_ = true;
      work_[i] = (features[i] - p.input_mean[i]) / p.input_std[i];
    }
    in_ = work_;
    out_ = work_ + p.widest();
    layer_ = invalid_ ? p.layer_count : 0;
    return !invalid_;
  }

  //! Runs the next layer; true once all have run. O(one layer).
  bool step() noexcept {
    const PolicyView<Scalar>& p = *view_;
    if (layer_ < 0) return false;
    if (layer_ >= p.layer_count) return true;
    const int rows = p.sizes[layer_ + 1], cols = p.sizes[layer_];
    const Scalar* w = p.parameters + offset_of(layer_);
    const Scalar* b = w + static_cast<long>(rows) * cols;
    for (int r = 0; r < rows; ++r) out_[r] = b[r];
    for (int c = 0; c < cols; ++c) {  // column-major: one column per input
      const Scalar x = in_[c];
      const Scalar* col = w + static_cast<long>(c) * rows;
      for (int r = 0; r < rows; ++r) out_[r] += col[r] * x;
    }
    const bool hidden = layer_ + 1 < p.layer_count;
    if (hidden)
      for (int r = 0; r < rows; ++r) out_[r] = std::tanh(out_[r]);
    Scalar* t = in_;
    in_ = out_;
    out_ = t;
    ++layer_;
    return layer_ >= p.layer_count;
  }

  //! The de-normalised, limited output (uslc::Policy::predict); call after step() returned true.
  PredictResult finish(Scalar* delta) const noexcept {
    const PolicyView<Scalar>& p = *view_;
    if (invalid_ || layer_ < p.layer_count) {
      for (int k = 0; k < kOutputs; ++k) delta[k] = 0;
      return PredictResult::invalid_input;
    }
    bool changed = false;
    Scalar norm2 = 0;
    for (int k = 0; k < kOutputs; ++k) {
      const Scalar raw = p.output_mean[k] + p.output_std[k] * in_[k];
      Scalar d = std::isnan(raw) ? Scalar(0) : raw;
      const Scalar lim = p.max_abs[k];
      d = d < -lim ? -lim : (d > lim ? lim : d);
      changed = changed || d != raw;
      delta[k] = d;
      norm2 += d * d;
    }
    const Scalar norm = std::sqrt(norm2);
    if (norm > p.max_norm) {
      const Scalar scale = p.max_norm / norm;
      for (int k = 0; k < kOutputs; ++k) delta[k] *= scale;
      changed = true;
    }
    return changed ? PredictResult::limited : PredictResult::ok;
  }

  //! The whole query at once (tests, host tools).
  PredictResult predict(const Scalar* features, Scalar* delta) noexcept {
    begin(features);
    while (!step()) {
    }
    return finish(delta);
  }

 private:
  long offset_of(int layer) const noexcept {
    long o = 0;
    for (int l = 0; l < layer; ++l)
      o += static_cast<long>(view_->sizes[l + 1]) * (view_->sizes[l] + 1);
    return o;
  }

  const PolicyView<Scalar>* view_ = nullptr;
  Scalar* work_ = nullptr;
  Scalar* in_ = nullptr;
  Scalar* out_ = nullptr;
  int layer_ = -1;
  bool invalid_ = false;
};

}  // namespace uslc::runtime
