#pragma once
//! Measurement noise in a sampled response: its level estimated from the data, and the response
//! with it removed, so that every indicator reads the response and not the noise (issue 20).

#include <cstddef>
#include <optional>
#include <span>
#include <vector>

namespace uslc {

//! A response whose estimated noise std is below this fraction of |amplitude| is read as it is:
//! a noise-free simulation estimates 1e-6 or less (tests/test_noise.cpp), and noise this small
//! moves no indicator by more than 0.01 % of the step.
inline constexpr double kNoiseThreshold = 1e-4;

//! The noise std of y [output units], white noise assumed: the median absolute third difference
//! over the finite samples, scaled to a Gaussian std (a third difference of white noise has
//! variance 20 sigma^2; a smooth response's third differences are of order y''' dt^3, and the
//! median ignores the few at a kink). 0 for fewer than 4 samples. Coloured noise reads low.
double estimate_noise_std(std::span<const double> y);

struct DenoiseOptions {
  double noise_std = 0.0;    //!< sigma [output units], e.g. estimate_noise_std(y)
  double gamma = 3.0;        //!< ICI confidence factor: larger smooths more (2 lets noise break
                             //!< the rule at narrow windows: peaks 3 sigma high)
  int max_half_width = 256;  //!< the widest window is 2 h + 1 samples (capped at a quarter of y)
  //! Of the local fits, 1 or 2. A quadratic keeps peaks and crossings sharper (1.4 ms against
  //! 2.4 ms on a 0.24 s rise at 1 % noise) but bulges past the knee where a monotone response
  //! meets its final value (+1.8 % on ah-sopdt-t5 at 3 %): a phantom overshoot, which also
  //! makes y* look reached. A line's estimate at the centre is the window's mean on a concave
  //! knee and never bulges.
  std::size_t degree = 1;
};

struct DenoisedSignal {
  std::vector<double> y;          //!< the estimate at every sample
  std::vector<double> std_error;  //!< its standard error [output units] (0 where y is unchanged)
};

//! y with the noise removed: at every sample a local polynomial fit (options.degree) whose
//! half-width is chosen there by the intersection-of-confidence-intervals rule (Katkovnik):
//! the widest window whose estimate stays within gamma standard errors of every narrower one,
//! the widths then median-filtered over 17 samples.
//! Narrow where the response moves (a peak, the rise), wide where it is flat (the settled tail,
//! which also makes the end value a mean over it). The index is the coordinate: samples are
//! taken as evenly spaced. Non-finite samples or sigma <= 0: y is returned unchanged.
//! With degree 1, an overshoot beyond doubt (the peak above the end value by gamma standard
//! errors of the difference) is read at the vertex of one local quadratic about that peak.
DenoisedSignal denoise(std::span<const double> y, const DenoiseOptions& options);

//! The quadratic a + b x + c x^2 (x = j - k, in samples) fitted about sample k of y on the
//! half-width the ICI rule chooses for quadratics there (the median of the widths within 8
//! samples): one fit, unbiased on a curve where a line's estimate is low by y'' h^2 / 6, and
//! free of the bias that a maximum or a first crossing over many noisy samples has.
struct LocalQuadratic {
  double a = 0.0, b = 0.0, c = 0.0;
  double std_error = 0.0;       //!< of a [output units]
  double from = 0.0, to = 0.0;  //!< its window, x in [from, to]
  //! Where it crosses the level inside its window, the root nearest x = 0; nullopt if it does
  //! not.
  std::optional<double> crossing(double level) const;
};
//! Throws std::invalid_argument unless y has 4 finite samples, options.noise_std > 0 and k is
//! inside it.
LocalQuadratic local_quadratic(std::span<const double> y, std::size_t k,
                               const DenoiseOptions& options);

//! Whether a denoised signal reaches a level in direction s (+1 or -1) beyond doubt: some
//! sample from `from` on exceeds it by gamma standard errors. A signal that creeps up to the
//! level and wobbles about it, as noise makes a loop that approaches y* from below, does not.
bool reaches_beyond_noise(const DenoisedSignal& d, std::size_t from, double level, double s,
                          double gamma) noexcept;

}  // namespace uslc
