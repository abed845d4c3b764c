#pragma once
//! Step-response indicators of samples as they stream in, with the definitions of metrics/:
//! the paper's eq. (2) indicators (paper_indicators) and the IAE (integral_criteria) are updated
//! per sample in O(1); the standard indicators (standard_step_info with the final sample as the
//! steady state) need the final value, so they come from a resumable pass over the window's
//! fixed-capacity buffer, a bounded number of samples per call. Header-only, no exceptions, no
//! allocation, Scalar = float or double: the same code runs in the host tests and on a
//! Cortex-M (docs/RUNTIME.md).
//!
//! Under measurement noise (NoiseReading), the pass reads the response through a centred moving
//! average, takes the end value as a mean over the tail and counts a level as reached only when
//! the average passes it by gamma of its standard errors: the embedded counterpart of
//! metrics/noise.hpp's denoising (a fixed width in place of the ICI rule, which needs a buffer
//! per width).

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
  //! What the noise leaves in them, as standard errors (0 when read without NoiseReading, and
  //! for a time not reached): metrics/evaluation's paper_std.
  Scalar paper_overshoot_std = 0, paper_error_std = 0, paper_rise_std = 0, paper_settle95_std = 0;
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

//! How a window reads a noisy response; the default (no smoothing) reads every sample as it is.
template <class Scalar>
struct NoiseReading {
  Scalar noise_std = 0;  //!< sigma of the measurement [output units]
  int half_width = 0;    //!< of the centred moving average [samples]; 0: none
  int tail_samples = 0;  //!< the end value's mean over the last this many samples; 0: the last
  Scalar gamma = 3;      //!< a level is reached when passed by gamma standard errors
};

//! The reading for a noise sigma: a moving average whose noise is 0.25 % of the step, at most
//! 1 % of the window wide (a wider box flattens the peak), and an end value whose noise is
//! 0.1 %, over at most the tail (tail_fraction of the window's samples). Noise-free: none.
template <class Scalar>
NoiseReading<Scalar> noise_reading(Scalar sigma, Scalar amplitude, Scalar window_samples,
                                   Scalar tail_fraction) noexcept {
  NoiseReading<Scalar> r{};
  if (!(sigma > 0)) return r;
  const Scalar amp = std::abs(amplitude);
  const Scalar box = sigma / (Scalar(0.0025) * amp), tail = sigma / (Scalar(0.001) * amp);
  const Scalar h = std::ceil((box * box - 1) / 2), h_max = std::floor(window_samples / 200);
  const Scalar m = std::ceil(tail * tail), m_max = std::floor(window_samples * tail_fraction);
  r.noise_std = sigma;
  r.half_width = static_cast<int>(h < h_max ? (h > 0 ? h : 0) : h_max);
  r.tail_samples = static_cast<int>(m < m_max ? m : m_max);
  return r;
}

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
  void begin(Scalar y_target, const StandardLevels<Scalar>& levels = {},
             const NoiseReading<Scalar>& noise = {}) noexcept {
    target_ = y_target;
    noise_ = noise;
    smooth_ = noise.half_width > 0 || noise.tail_samples > 1;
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
    phase_ = smooth_ && std::isfinite(y_final_) ? Phase::tail_mean : Phase::pass;
    const int tail = noise_.tail_samples < n_ ? noise_.tail_samples : n_;
    tail_start_ = tail > 1 ? n_ - tail : n_ - 1;
    k_ = phase_ == Phase::tail_mean ? tail_start_ : 0;
    tail_sum_ = 0;
    diverged_ = !std::isfinite(y_final_) || n_ == 0;
    if (diverged_) k_ = n_;
    if (phase_ == Phase::pass) set_levels();
  }

  //! Advances the pass by at most max_samples samples; true once it is complete. O(max_samples).
  bool finalize_step(int max_samples) noexcept {
    if (!finalizing_) return done_;
    if (phase_ == Phase::tail_mean) {
      const int end = (n_ - k_ > max_samples) ? k_ + max_samples : n_;
      for (; k_ < end; ++k_) tail_sum_ += y_[k_];
      if (k_ < n_) return false;
      y_final_ = tail_sum_ / Scalar(n_ - tail_start_);
      diverged_ = !std::isfinite(y_final_);
      k_ = diverged_ ? n_ : 0;
      phase_ = Phase::pass;
      set_levels();
      return false;
    }
    const int end = (n_ - k_ > max_samples) ? k_ + max_samples : n_;
    for (; k_ < end; ++k_) {
      if (has_u_ && t_[k_] >= u_tail_from_) {  // before the divergence exit: a plain sum
        u_sum_ += u_[k_];
        ++u_count_;
      }
      const Scalar d = smooth_ ? smoothed(k_) : y_[k_];
      if (!std::isfinite(d)) {  // a diverged sample: the diverged result
        diverged_ = true;
        k_ = n_;
        break;
      }
      if (smooth_) read_smoothed(k_, d);
      const Scalar v = fs_ * d;
      if (i_low_ == n_ && v >= low_) i_low_ = k_;
      if (i_high_ == n_ && v >= high_) i_high_ = k_;
      if (i_high_ != n_) {
        if (d < y_min_) y_min_ = d;
        if (d > y_max_) y_max_ = d;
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
    if (smooth_) {  // the paper's indicators as the pass read them
      out.paper_overshoot = (s_ * sv_peak_ - y_final_) / y_final_;
      out.paper_error = target_ - y_final_;
      out.paper_rise = s_rise_.time - t0_;
      out.paper_settle95 = s_settle_.time - t0_;
      const Scalar se_end = noise_.noise_std / std::sqrt(Scalar(n_ - tail_start_));
      out.paper_overshoot_std = std::sqrt(peak_se_ * peak_se_ + se_end * se_end) / std::abs(y_final_);
      out.paper_error_std = se_end;
      const Scalar longest = t_prev_ - t0_;
      out.paper_rise_std = std::isnan(s_rise_.time) ? Scalar(0) : (s_rise_.std < longest ? s_rise_.std : longest);
      out.paper_settle95_std = std::isnan(s_settle_.time) ? Scalar(0) : (s_settle_.std < longest ? s_settle_.std : longest);
      out.y_variation = s_y_var_;
      out.u_variation = s_u_var_;
      out.error_sign_changes = s_sign_changes_;
    }
    result_standard(out);
  }

 private:
  enum class Phase : unsigned char { tail_mean, pass };

  //! A level's first reach in the smoothed response: the time it is crossed, kept once the
  //! average passes it by the margin before falling back below it; with its standard error
  //! (time_std where it was crossed).
  struct Reach {
    Scalar time = 0, pending = 0, level = 0, std = 0, pending_std = 0;
    bool armed = false;
    void reset(Scalar at) noexcept {
      level = at;
      time = pending = std::numeric_limits<Scalar>::quiet_NaN();
      std = pending_std = 0;
      armed = false;
    }
    void update(Scalar v, Scalar v_prev, Scalar t, Scalar t_prev, Scalar margin,
                Scalar time_std) noexcept {
      if (!std::isnan(time)) return;
      if (!(v >= level)) {
        armed = false;
        return;
      }
      if (!armed) {
        Scalar frac = (level - v_prev) / (v - v_prev);
        if (!(frac >= 0 && frac <= 1)) frac = 1;
        pending = t_prev + frac * (t - t_prev);
        pending_std = time_std;
        armed = true;
      }
      if (v >= level + margin) time = pending, std = pending_std;
    }
  };

  void set_levels() noexcept {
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
    lo_ = 0, hi_ = -1;
    box_sum_ = u_box_sum_ = box_moment_ = 0;
    peak_se_ = 0;
    s_u_var_ = 0;
    sv_peak_ = -inf();
    s_rise_.reset(rise_level_), s_settle_.reset(settle_level_);
    s_y_var_ = 0;
    s_sign_changes_ = s_last_sign_ = 0;
  }

  //! The centred moving average at sample j (narrower near the ends, where the window must stay
  //! centred): O(1) amortised, the pass visits j in order.
  Scalar smoothed(int j) noexcept {
    int h = noise_.half_width;
    if (h > j) h = j;
    if (h > n_ - 1 - j) h = n_ - 1 - j;
    // box_moment_ = sum (i - lo) y_i: its terms stay of the box's size (floats keep it exact
    // enough), and moving lo on takes the box's sum off it.
    while (hi_ < j + h) {
      ++hi_;
      box_sum_ += y_[hi_];
      box_moment_ += Scalar(hi_ - lo_) * y_[hi_];
      if (has_u_) u_box_sum_ += u_[hi_];
    }
    while (lo_ < j - h) {
      box_sum_ -= y_[lo_];
      if (has_u_) u_box_sum_ -= u_[lo_];
      ++lo_;
      box_moment_ -= box_sum_;
    }
    return box_sum_ / Scalar(hi_ - lo_ + 1);
  }

  //! The paper's peak and crossings, the variation and the error's sign changes, on the average.
  void read_smoothed(int j, Scalar d) noexcept {
    const Scalar v = s_ * d;
    const Scalar se = noise_.noise_std / std::sqrt(Scalar(hi_ - lo_ + 1));
    const Scalar margin = noise_.gamma * se;
    if (v > sv_peak_) sv_peak_ = v, peak_se_ = se;
    // The box's least-squares slope [1/s]: sum (i - j) y_i / sum (i - j)^2 over i in [lo, hi];
    // a box of one sample (no smoothing, or the ends) takes its neighbours'.
    Scalar slope = 0;
    if (hi_ > lo_) {
      const Scalar h = Scalar(hi_ - lo_) / 2;
      const Scalar spread = h * (h + 1) * (2 * h + 1) / 3;
      const Scalar dt = (t_[hi_] - t_[lo_]) / Scalar(hi_ - lo_);
      slope = (box_moment_ - Scalar(j - lo_) * box_sum_) / spread / dt;
    } else if (n_ > 1) {
      const int a = j > 0 ? j - 1 : j, b = j + 1 < n_ ? j + 1 : j;
      slope = (y_[b] - y_[a]) / (t_[b] - t_[a]);
    }
    const Scalar time_std = slope != 0 ? se / std::abs(slope) : inf();
    if (j > 0) {
      s_rise_.update(v, sv_prev_, t_[j], t_[j - 1], margin, time_std);
      s_settle_.update(v, sv_prev_, t_[j], t_[j - 1], margin, time_std);
      s_y_var_ += std::abs(d - sd_prev_);
      if (has_u_) s_u_var_ += std::abs(u_box_sum_ / Scalar(hi_ - lo_ + 1) - su_prev_);
    } else {
      s_rise_.update(v, v, t_[j], t_[j], margin, time_std);
      s_settle_.update(v, v, t_[j], t_[j], margin, time_std);
    }
    // A sign change of the error counts once it is beyond the noise (a Schmitt trigger): a
    // settled average wanders about the target by its noise and would flip it at every sample.
    const Scalar e = target_ - d;
    const int sign = e > margin ? 1 : (e < -margin ? -1 : 0);
    if (sign != 0) {
      if (s_last_sign_ != 0 && sign != s_last_sign_) ++s_sign_changes_;
      s_last_sign_ = sign;
    }
    sv_prev_ = v;
    sd_prev_ = d;
    su_prev_ = has_u_ ? u_box_sum_ / Scalar(hi_ - lo_ + 1) : Scalar(0);
  }

  void result_standard(WindowIndicators<Scalar>& out) const noexcept {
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
  // reading through the noise (smooth_)
  NoiseReading<Scalar> noise_{};
  bool smooth_ = false;
  Phase phase_ = Phase::pass;
  int tail_start_ = 0, lo_ = 0, hi_ = -1;
  Scalar tail_sum_ = 0, box_sum_ = 0, sv_peak_ = 0, sv_prev_ = 0, sd_prev_ = 0, s_y_var_ = 0;
  Scalar u_box_sum_ = 0, su_prev_ = 0, s_u_var_ = 0, box_moment_ = 0, peak_se_ = 0;
  Reach s_rise_{}, s_settle_{};
  int s_sign_changes_ = 0, s_last_sign_ = 0;
  int sign_changes_ = 0, last_sign_ = 0;
  bool has_u_ = false;
};

}  // namespace uslc::runtime
