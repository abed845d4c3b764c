#pragma once
//! The relay of a relay-feedback test (Åström and Hägglund's autotuner): u = +d while the
//! error e = r - y is above the hysteresis h, -d while it is below -h, and unchanged in between.
//! It switches on at +d (or -d if the first error is below -h). Sampled: it decides at each
//! sample and the plant holds its output until the next (what a digital relay does), so the
//! loop oscillates at the frequency where the plant's phase, with that hold, is
//! -180 deg + asin(h / a), a the output's oscillation amplitude.

namespace uslc {

class Relay {
 public:
  Relay(double amplitude, double hysteresis) noexcept : d_(amplitude), h_(hysteresis) {}

  //! The relay's output for the error r - y. Per tick: noexcept, no allocation.
  double update(double r, double y) noexcept {
    const double e = r - y;
    if (e > h_)
      u_ = d_;
    else if (e < -h_)
      u_ = -d_;
    else if (u_ == 0.0)
      u_ = d_;
    return u_;
  }

 private:
  double d_, h_;
  double u_ = 0.0;
};

}  // namespace uslc
