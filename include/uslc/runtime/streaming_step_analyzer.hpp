#pragma once
//! Step-response indicators of samples as they stream in, with the definitions of metrics/:
//! the paper's eq. (2) indicators (paper_indicators) and the IAE (integral_criteria) are updated
//! per sample in O(1); the standard indicators (standard_step_info with the final sample as the
//! steady state) need the final value, so they come from a resumable pass over the window's
//! fixed-capacity buffer, a bounded number of samples per call. Header-only, no exceptions, no
//! allocation, Scalar = float or double: the same code runs in the host tests and on a
//! Cortex-M (docs/RUNTIME.md).

#include <cmath>
#include <limits>

namespace uslc::runtime {

//! The indicators of one window, relative to its start (t0 = the first sample, y measured from
//! the level before the step). Field meanings as in metrics/ (PaperIndicators, StandardStepInfo,
//! IntegralCriteria::iae); a not-reached paper time is NaN here (nullopt there).
template <class Scalar>
struct WindowIndicators {
  // eq. (2), paper_indicators
  Scalar paper_overshoot = 0;  //!< phi_sigma (fraction)
  Scalar paper_error = 0;      //!< phi_e = y* - y_end [output units]
  Scalar paper_rise = 0;       //!< phi_tr [s], NaN if y* was never reached
  Scalar paper_settle95 = 0;   //!< phi_tt [s], NaN if 0.95 y* was never reached
  // standard_step_info(t, y, t0, steady_state = final sample, options, y_initial = 0)
  Scalar rise_time = 0;        //!< [s]
  Scalar settling_time = 0;    //!< [s]
  Scalar settling_min = 0;
  Scalar settling_max = 0;
  Scalar overshoot = 0;        //!< [%]
  Scalar undershoot = 0;       //!< [%]
  Scalar peak = 0;
  Scalar peak_time = 0;        //!< [s]
  Scalar steady_state = 0;
  Scalar iae = 0;              //!< integral of |y* - y| dt [units*s]
  //! max |y - y_final| over the window's tail (the last tail_fraction of its duration) and over
  //! the stretch of the same length before it: an oscillation that does not die out (a marginal
  //! or unstable loop) keeps the two alike; a converging response shrinks it. NaN if diverged.
  Scalar tail_deviation = 0;
  Scalar pre_tail_deviation = 0;
  // response_shape (metrics/response_shape.hpp), u measured from its value before the step
  Scalar u_final = 0;          //!< mean u over the last 10 % of the window; 0 without u
  Scalar u_variation = 0;      //!< sum |u[k+1] - u[k]|
  Scalar y_variation = 0;      //!< sum |y[k+1] - y[k]|
  int error_sign_changes = 0;  //!< sign changes of y* - y, zeros skipped
  bool has_u = false;          //!< u was recorded
  int samples = 0;
  Scalar duration = 0;         //!< time of the last sample [s]
};

//! Band and rise levels of the standard indicators (StepInfoOptions).
template <class Scalar>
struct StandardLevels {
  Scalar settling_band = Scalar(0.02);
  Scalar rise_low = Scalar(0.1);
  Scalar rise_high = Scalar(0.9);
};

template <class Scalar>
class StreamingStepAnalyzer {
 public:
  //! Storage for capacity samples of t, y and (optional, may be null) u: the caller's arrays,
  //! which must outlive use.
  void attach(Scalar* t, Scalar* y, int capacity, Scalar* u = nullptr) noexcept {
    t_ = t;
    y_ = y;
    u_ = u;
    capacity_ = capacity > 0 && t && y ? capacity : 0;
    n_ = 0;
  }
  int capacity() const noexcept { return capacity_; }
  int size() const noexcept { return n_; }
  const Scalar* times() const noexcept { return t_; }
  const Scalar* values() const noexcept { return y_; }

  //! Starts a window: a step to y_target (!= 0) from 0.
  void begin(Scalar y_target, const StandardLevels<Scalar>& levels = {}) noexcept {
    target_ = y_target;
    s_ = y_target > 0 ? Scalar(1) : Scalar(-1);
    levels_ = levels;
    n_ = 0;
    rise_level_ = s_ * y_target;
    settle_level_ = Scalar(0.95) * s_ * y_target;
    rise_time_ = settle_time_ = nan();
    v_peak_ = -inf();
    iae2_ = 0;
    y_var_ = u_var_ = 0;
    sign_changes_ = last_sign_ = 0;
    has_u_ = false;
    finalizing_ = false;
    done_ = false;
  }

  //! One sample (t strictly increasing from the first, which is the step time). O(1). Returns
  //! false (sample dropped) when the buffer is full.
  bool add(Scalar t, Scalar y) noexcept { return add(t, y, Scalar(0), false); }
  //! With the control input u (stored if attached with a u buffer).
  bool add(Scalar t, Scalar y, Scalar u) noexcept { return add(t, y, u, u_ != nullptr); }

  bool add(Scalar t, Scalar y, Scalar u, bool with_u) noexcept {
    if (n_ >= capacity_) return false;
    const Scalar e = target_ - y;
    const int sign = e > 0 ? 1 : (e < 0 ? -1 : 0);
    if (sign != 0) {
      if (last_sign_ != 0 && sign != last_sign_) ++sign_changes_;
      last_sign_ = sign;
    }
    if (n_ > 0) {
      y_var_ += std::abs(y - y_[n_ - 1]);
      if (with_u && has_u_) u_var_ += std::abs(u - u_[n_ - 1]);
    }
    if (with_u) {
      u_[n_] = u;
      has_u_ = true;
    }
    const Scalar v = s_ * y;
    const Scalar ae = std::abs(target_ - y);
    if (n_ == 0) {
      t0_ = t;
      if (v > v_peak_) v_peak_ = v;
      if (v >= rise_level_) rise_time_ = t;
      if (v >= settle_level_) settle_time_ = t;
    } else {
      if (v > v_peak_) v_peak_ = v;  // NaN never becomes the peak
      cross(rise_time_, rise_level_, v, t);
      cross(settle_time_, settle_level_, v, t);
      iae2_ += (t - t_prev_) * (ae_prev_ + ae);
    }
    t_prev_ = t;
    v_prev_ = v;
    ae_prev_ = ae;
    t_[n_] = t;
    y_[n_] = y;
    ++n_;
    return true;
  }

  //! The paper's indicators and IAE so far (valid for >= 1 sample), as if the window ended now.
  void paper(WindowIndicators<Scalar>& out) const noexcept {
    const Scalar y_end = n_ > 0 ? y_[n_ - 1] : nan();
    const Scalar y_peak = s_ * v_peak_;
    out.paper_overshoot = (y_peak - y_end) / y_end;
    out.paper_error = target_ - y_end;
    out.paper_rise = rise_time_ - t0_;
    out.paper_settle95 = settle_time_ - t0_;
    out.iae = Scalar(0.5) * iae2_;
    out.samples = n_;
    out.duration = n_ > 0 ? t_prev_ - t0_ : Scalar(0);
    out.y_variation = y_var_;
    out.u_variation = u_var_;
    out.error_sign_changes = sign_changes_;
    out.has_u = has_u_;
  }

  //! Starts the standard-indicator pass over the buffer (diverged: as a non-finite steady state).
  void start_finalize(bool diverged = false, Scalar tail_fraction = Scalar(0.25)) noexcept {
    finalizing_ = true;
    tail_from_ = n_ > 0 ? t0_ + (Scalar(1) - tail_fraction) * (t_prev_ - t0_) : Scalar(0);
    pre_from_ = n_ > 0 ? t0_ + (Scalar(1) - 2 * tail_fraction) * (t_prev_ - t0_) : Scalar(0);
    tail_dev_ = pre_dev_ = 0;
    u_tail_from_ = n_ > 0 ? t_prev_ - Scalar(0.1) * (t_prev_ - t0_) : Scalar(0);  // kShapeTailFraction
    u_sum_ = 0;
    u_count_ = 0;
    done_ = false;
    k_ = 0;
    y_final_ = n_ > 0 && !diverged ? y_[n_ - 1] : nan();
    const Scalar d_final = y_final_;
    fs_ = d_final > 0 ? Scalar(1) : (d_final < 0 ? Scalar(-1) : Scalar(0));
    size_ = std::abs(d_final);
    low_ = levels_.rise_low * size_;
    high_ = levels_.rise_high * size_;
    band_ = levels_.settling_band * size_;
    i_low_ = i_high_ = n_;
    i_peak_ = 0;
    settled_ = 0;
    v_max_ = -inf();
    v_min_ = inf();
    peak_ = Scalar(-1);
    y_min_ = inf();
    y_max_ = -inf();
    diverged_ = !std::isfinite(y_final_) || n_ == 0;
    if (diverged_) k_ = n_;
  }

  //! Advances the pass by at most max_samples samples; true once it is complete. O(max_samples).
  bool finalize_step(int max_samples) noexcept {
    if (!finalizing_) return done_;
    const int end = (n_ - k_ > max_samples) ? k_ + max_samples : n_;
    for (; k_ < end; ++k_) {
      if (has_u_ && t_[k_] >= u_tail_from_) {  // before the divergence exit: a plain sum
        u_sum_ += u_[k_];
        ++u_count_;
      }
      const Scalar d = y_[k_];
      if (!std::isfinite(d)) {  // a diverged sample: the diverged result
        diverged_ = true;
        k_ = n_;
        break;
      }
      const Scalar v = fs_ * d;
      if (i_low_ == n_ && v >= low_) i_low_ = k_;
      if (i_high_ == n_ && v >= high_) i_high_ = k_;
      if (i_high_ != n_) {
        if (y_[k_] < y_min_) y_min_ = y_[k_];
        if (y_[k_] > y_max_) y_max_ = y_[k_];
      }
      if (std::abs(d - y_final_) >= band_) settled_ = k_ + 1;
      if (v > v_max_) v_max_ = v;
      if (v < v_min_) v_min_ = v;
      const Scalar dev = std::abs(d - y_final_);
      if (t_[k_] >= tail_from_) {
        if (dev > tail_dev_) tail_dev_ = dev;
      } else if (t_[k_] >= pre_from_ && dev > pre_dev_) {
        pre_dev_ = dev;
      }
      const Scalar a = std::abs(d);
      if (a > peak_) {
        peak_ = a;
        i_peak_ = k_;
      }
    }
    if (k_ >= n_) {
      finalizing_ = false;
      done_ = true;
    }
    return done_;
  }

  bool finalized() const noexcept { return done_; }

  //! Everything, once finalize_step returned true.
  void result(WindowIndicators<Scalar>& out) const noexcept {
    paper(out);
    out.tail_deviation = diverged_ ? nan() : tail_dev_;
    out.pre_tail_deviation = diverged_ ? nan() : pre_dev_;
    out.u_final = u_count_ > 0 ? u_sum_ / Scalar(u_count_) : Scalar(0);
    if (diverged_) {
      out.rise_time = out.settling_time = out.settling_min = out.settling_max = nan();
      out.overshoot = out.undershoot = out.steady_state = nan();
      out.peak = out.peak_time = inf();
      return;
    }
    out.peak = peak_;
    out.peak_time = t_[i_peak_] - t0_;
    out.steady_state = y_final_;
    if (fs_ == 0) {
      out.rise_time = out.settling_time = out.settling_min = out.settling_max = nan();
      out.overshoot = out.undershoot = nan();
      return;
    }
    out.rise_time = i_high_ < n_ ? t_[i_high_] - t_[i_low_] : nan();
    out.settling_time = settled_ < n_ ? t_[settled_] - t0_ : nan();
    out.settling_min = i_high_ < n_ ? (y_min_ < y_final_ ? y_min_ : y_final_) : nan();
    out.settling_max = i_high_ < n_ ? (y_max_ > y_final_ ? y_max_ : y_final_) : nan();
    out.overshoot = v_max_ > size_ ? Scalar(100) * (v_max_ - size_) / size_ : Scalar(0);
    out.undershoot = v_min_ < 0 ? Scalar(-100) * v_min_ / size_ : Scalar(0);
  }

 private:
  static constexpr Scalar nan() noexcept { return std::numeric_limits<Scalar>::quiet_NaN(); }
  static constexpr Scalar inf() noexcept { return std::numeric_limits<Scalar>::infinity(); }

  //! paper_indicators' Crossing::update: first reach of a level, interpolated in the interval.
  void cross(Scalar& time, Scalar level, Scalar v, Scalar t) const noexcept {
    if (!std::isnan(time) || !(v >= level)) return;
    Scalar frac = (level - v_prev_) / (v - v_prev_);
    if (!(frac >= 0 && frac <= 1)) frac = 1;
    time = t_prev_ + frac * (t - t_prev_);
  }

  Scalar* t_ = nullptr;
  Scalar* y_ = nullptr;
  Scalar* u_ = nullptr;
  int capacity_ = 0;
  int n_ = 0;
  StandardLevels<Scalar> levels_{};
  // streaming state
  Scalar target_ = 1, s_ = 1, rise_level_ = 1, settle_level_ = Scalar(0.95);
  Scalar rise_time_ = 0, settle_time_ = 0, v_peak_ = 0, iae2_ = 0;
  Scalar t0_ = 0, t_prev_ = 0, v_prev_ = 0, ae_prev_ = 0;
  // finalize pass state
  bool finalizing_ = false, done_ = false, diverged_ = false;
  int k_ = 0, i_low_ = 0, i_high_ = 0, i_peak_ = 0, settled_ = 0;
  Scalar y_final_ = 0, fs_ = 0, size_ = 0, low_ = 0, high_ = 0, band_ = 0;
  Scalar v_max_ = 0, v_min_ = 0, peak_ = 0, y_min_ = 0, y_max_ = 0, tail_from_ = 0, tail_dev_ = 0;
  Scalar pre_from_ = 0, pre_dev_ = 0, u_tail_from_ = 0, u_sum_ = 0;
  int u_count_ = 0;
  Scalar y_var_ = 0, u_var_ = 0;
  int sign_changes_ = 0, last_sign_ = 0;
  bool has_u_ = false;
};

}  // namespace uslc::runtime
