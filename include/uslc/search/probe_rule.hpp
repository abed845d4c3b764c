#pragma once
//! The probe rule: single-gain probes, one gain at a time up and down by exp(scale), for when
//! the policy's direction fails at small steps. One rule for the tuner's CoordinateProbes and
//! the runtime's Refinement::probes; header-only, noexcept, allocation-free (the runtime judges
//! a probe on a controller).
//!
//! The six probes are tried in turn (Kp up, Kp down, Ki up, ..., Kd down). One that improves
//! comes first again (a pattern move), and its reverse, which only goes back to a worse point, is
//! skipped next. After kFailuresToHalve failed probes in a row the scale halves. The skip is
//! taken whenever no failure is counted, so also at the start and right after a halving (with
//! Kp up as the last good probe until one improves, Kp down waits for the next round): the
//! tuner's rule as its results were pinned (tests/golden).

namespace uslc {

template <class Scalar>
class ProbeRule {
 public:
  //! Failed probes in a row after which the scale halves: five, every probe but the reverse of
  //! the last improving one (the order runs on across a halving, so the sixth comes next).
  static constexpr int kFailuresToHalve = 5;

  constexpr explicit ProbeRule(Scalar scale) noexcept : scale_(scale) {}

  int gain() const noexcept { return probe_ / 2; }  //!< 0: Kp, 1: Ki, 2: Kd
  //! ln of the factor the probe multiplies its gain by.
  Scalar log_factor() const noexcept { return probe_ % 2 ? -scale_ : scale_; }
  Scalar scale() const noexcept { return scale_; }

  //! The probe improved the best: it comes first again.
  void improved() noexcept {
    good_probe_ = probe_;
    failures_ = 0;
  }
  //! The scale times factor, at most cap (a bolder probe after an improvement).
  void grow(Scalar factor, Scalar cap) noexcept {
    scale_ = scale_ * factor < cap ? scale_ * factor : cap;
  }
  //! The probe failed: the next one (not the reverse of a probe that just improved); the scale
  //! halves after kFailuresToHalve in a row.
  void failed() noexcept {
    probe_ = (probe_ + 1) % 6;
    if (failures_ == 0 && probe_ == (good_probe_ ^ 1)) probe_ = (probe_ + 1) % 6;
    if (++failures_ >= kFailuresToHalve) failures_ = 0, scale_ *= Scalar(0.5);
  }
  //! Probing again after a pause: the probe that last improved comes first.
  void resume() noexcept { probe_ = good_probe_; }

 private:
  Scalar scale_;
  int probe_ = 0;       // 0..5: gain probe_ / 2, up if even, down if odd
  int good_probe_ = 0;  // the probe that last improved
  int failures_ = 0;    // since the last improvement or halving
};

}  // namespace uslc
