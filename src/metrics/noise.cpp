#include "uslc/metrics/noise.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <optional>
#include <stdexcept>
#include <utility>

namespace uslc {

double estimate_noise_std(std::span<const double> y) {
  std::vector<double> d;
  d.reserve(y.size());
  for (std::size_t k = 3; k < y.size(); ++k) {
    const double v = y[k] - 3.0 * y[k - 1] + 3.0 * y[k - 2] - y[k - 3];
    if (std::isfinite(v)) d.push_back(std::abs(v));
  }
  if (d.empty()) return 0.0;
  const auto mid = d.begin() + static_cast<std::ptrdiff_t>(d.size() / 2);
  std::nth_element(d.begin(), mid, d.end());
  // median |N(0, 20 sigma^2)| = 0.6744898 sqrt(20) sigma
  return *mid / (0.6744897501960817 * std::sqrt(20.0));
}

namespace {

using Real = long double;  // the prefix sums of j^2 y over 1e4 samples keep 1e-10 of a window's

//! sum_{x=1}^{m} x^p for p = 0..4 (m >= 0).
std::array<Real, 5> power_sums(Real m) {
  const Real f1 = m * (m + 1) / 2;
  return {m, f1, m * (m + 1) * (2 * m + 1) / 6, f1 * f1,
          m * (m + 1) * (2 * m + 1) * (3 * m * m + 3 * m - 1) / 30};
}

//! Running sums of j^q y_j (q = 0, 1, 2) before each index: any window's moments in O(1).
struct PrefixMoments {
  std::vector<std::array<Real, 3>> s;
  explicit PrefixMoments(std::span<const double> y) : s(y.size() + 1) {
    for (std::size_t j = 0; j < y.size(); ++j) {
      const Real jj = static_cast<Real>(j);
      s[j + 1] = {s[j][0] + y[j], s[j][1] + jj * y[j], s[j][2] + jj * jj * y[j]};
    }
  }
};

struct LocalFit {
  Real value;     //!< the fit at the centre sample
  Real variance;  //!< of that value, in units of sigma^2
};

//! The least-squares polynomial of this degree (2 at most; less where the window has fewer
//! points) through the samples lo..hi, evaluated at k, in the local coordinate x = j - k.
LocalFit local_fit(const PrefixMoments& m, std::size_t lo, std::size_t hi, std::size_t k,
                   std::size_t degree = 2) {
  const Real kk = static_cast<Real>(k);
  const auto& a = m.s[lo];
  const auto& b = m.s[hi + 1];
  const Real s0 = b[0] - a[0], s1 = b[1] - a[1], s2 = b[2] - a[2];
  const Real t0 = s0, t1 = s1 - kk * s0, t2 = s2 - 2 * kk * s1 + kk * kk * s0;
  const std::array<Real, 5> right = power_sums(static_cast<Real>(hi - k));
  const std::array<Real, 5> left = power_sums(static_cast<Real>(k - lo));
  std::array<Real, 5> S{};
  for (int p = 0; p < 5; ++p) S[p] = right[p] + (p % 2 == 0 ? left[p] : -left[p]) + (p == 0);
  const std::size_t points = std::min(hi - lo, degree) + 1;
  if (points >= 3) {
    const Real c0 = S[2] * S[4] - S[3] * S[3];
    const Real c1 = S[3] * S[2] - S[1] * S[4];
    const Real c2 = S[1] * S[3] - S[2] * S[2];
    const Real det = S[0] * c0 + S[1] * c1 + S[2] * c2;
    return {(c0 * t0 + c1 * t1 + c2 * t2) / det, c0 / det};
  }
  if (points == 2) {
    const Real det = S[0] * S[2] - S[1] * S[1];
    return {(S[2] * t0 - S[1] * t1) / det, S[2] / det};
  }
  return {t0 / S[0], 1 / S[0]};
}

//! The least-squares quadratic through the samples lo..hi (at least 3), its coefficients in
//! x = j - k, with the variance of its value at x = 0 in units of sigma^2.
std::pair<std::array<Real, 3>, Real> local_quadratic_fit(const PrefixMoments& m, std::size_t lo,
                                                         std::size_t hi, std::size_t k) {
  const Real kk = static_cast<Real>(k);
  const auto& a = m.s[lo];
  const auto& b = m.s[hi + 1];
  const Real s0 = b[0] - a[0], s1 = b[1] - a[1], s2 = b[2] - a[2];
  const std::array<Real, 3> t = {s0, s1 - kk * s0, s2 - 2 * kk * s1 + kk * kk * s0};
  const std::array<Real, 5> right = power_sums(static_cast<Real>(hi - k));
  const std::array<Real, 5> left = power_sums(static_cast<Real>(k - lo));
  std::array<Real, 5> S{};
  for (int p = 0; p < 5; ++p) S[p] = right[p] + (p % 2 == 0 ? left[p] : -left[p]) + (p == 0);
  // The inverse of the symmetric moment matrix [S_{i+j}] by its cofactors.
  const Real i00 = S[2] * S[4] - S[3] * S[3], i01 = S[2] * S[3] - S[1] * S[4],
             i02 = S[1] * S[3] - S[2] * S[2], i11 = S[0] * S[4] - S[2] * S[2],
             i12 = S[1] * S[2] - S[0] * S[3], i22 = S[0] * S[2] - S[1] * S[1];
  const Real det = S[0] * i00 + S[1] * i01 + S[2] * i02;
  return {
      {(i00 * t[0] + i01 * t[1] + i02 * t[2]) / det, (i01 * t[0] + i11 * t[1] + i12 * t[2]) / det,
       (i02 * t[0] + i12 * t[1] + i22 * t[2]) / det},
      i00 / det};
}

//! The half-widths tried, about sqrt(2) apart.
constexpr std::array<int, 16> kHalfWidths = {1,  2,  3,  4,  6,  8,   11,  16,
                                             23, 32, 45, 64, 91, 128, 181, 256};

//! The intersection-of-confidence-intervals rule over estimates of one value from ever wider
//! windows (fit(i): value and variance / sigma^2 of the i-th, nullopt past the widest): the
//! last estimate whose interval meets every narrower one's, and its index (0 for `first`).
struct IciChoice {
  std::size_t index = 0;
  LocalFit fit;
};
template <class Fit>
IciChoice ici(Real first, Real sigma, double gamma, Fit fit) {
  Real lower = -std::numeric_limits<Real>::infinity(), upper = -lower;
  IciChoice chosen{0, {first, 1}};
  for (std::size_t i = 0;; ++i) {
    const std::optional<LocalFit> f = fit(i);
    if (!f) return chosen;
    const Real half = gamma * sigma * std::sqrt(std::max<Real>(f->variance, 0));
    lower = std::max(lower, f->value - half);
    upper = std::min(upper, f->value + half);
    if (lower > upper) return chosen;  // this window's estimate left the narrower ones' intervals
    chosen = {i, *f};
  }
}

//! Each index replaced by the median of its neighbours' within +-radius: the rule breaks early
//! by chance at a few samples (at gamma 3, a few in a hundred), and those would carry nearly
//! the raw noise into the peak, which reads the most extreme sample.
std::vector<std::size_t> median_filtered(const std::vector<std::size_t>& v, std::size_t radius) {
  std::vector<std::size_t> out(v.size()), window;
  for (std::size_t k = 0; k < v.size(); ++k) {
    const std::size_t lo = k >= radius ? k - radius : 0, hi = std::min(v.size() - 1, k + radius);
    window.assign(v.begin() + static_cast<std::ptrdiff_t>(lo),
                  v.begin() + static_cast<std::ptrdiff_t>(hi) + 1);
    const auto mid = window.begin() + static_cast<std::ptrdiff_t>(window.size() / 2);
    std::nth_element(window.begin(), mid, window.end());
    out[k] = *mid;
  }
  return out;
}

//! The peak of a denoised step response where it exceeds the end value by gamma standard errors
//! of the difference, and the samples from where the response last crossed the end value
//! before it (the hump's rise).
struct Hump {
  std::size_t peak, rise;
};
std::optional<Hump> overshoot_hump(const DenoisedSignal& d, double gamma) {
  const std::size_t n = d.y.size();
  const double end = d.y[n - 1], s = end >= d.y[0] ? 1.0 : -1.0;
  std::size_t peak = 0;
  for (std::size_t k = 1; k + 1 < n; ++k)
    if (s * d.y[k] > s * d.y[peak]) peak = k;
  if (!(s * (d.y[peak] - end) > gamma * std::hypot(d.std_error[peak], d.std_error[n - 1])))
    return std::nullopt;
  std::size_t from = peak;
  while (from > 0 && s * (d.y[from - 1] - end) > 0.0) --from;
  return Hump{peak, peak - from};
}

//! Local fits of y with ICI-chosen widths (y finite, sigma > 0, at least 4 samples).
class Smoother {
 public:
  Smoother(std::span<const double> y, const DenoiseOptions& o)
      : y_(y),
        m_(y),
        sigma_(o.noise_std),
        gamma_(o.gamma),
        cap_(std::min(o.max_half_width, static_cast<int>(y.size() / 4))) {}

  //! The fit of this degree about k on the i-th half-width.
  LocalFit fit(std::size_t k, std::size_t i, std::size_t degree) const {
    const auto [lo, hi] = window(k, i);
    return local_fit(m_, lo, hi, k, degree);
  }
  //! The ICI width indices of samples lo..hi for fits of this degree, median-filtered; the
  //! half-widths at most `cap` (the options' cap if larger).
  std::vector<std::size_t> widths(std::size_t lo, std::size_t hi, std::size_t degree,
                                  int cap = std::numeric_limits<int>::max()) const {
    cap = std::min(cap, cap_);
    std::vector<std::size_t> width(hi - lo + 1);
    for (std::size_t k = lo; k <= hi; ++k)
      width[k - lo] = ici(y_[k], sigma_, gamma_, [&](std::size_t i) {
                        if (i == kHalfWidths.size() || (i > 0 && kHalfWidths[i] > cap))
                          return std::optional<LocalFit>();
                        return std::optional(fit(k, i, degree));
                      }).index;
    return median_filtered(width, 8);
  }
  //! The quadratic about k on the median of the ICI widths within 8 samples of it (half-widths
  //! at most `cap`).
  LocalQuadratic quadratic(std::size_t k, int cap = std::numeric_limits<int>::max(),
                           std::size_t at_least = 0) const {
    const std::size_t lo = k >= 8 ? k - 8 : 0, hi = std::min(y_.size() - 1, k + 8);
    const std::size_t i = std::max(at_least, widths(lo, hi, 2, cap)[k - lo]);
    const auto [wlo, whi] = window(k, i);
    const auto [c, variance] = local_quadratic_fit(m_, wlo, whi, k);
    return {static_cast<double>(c[0]),
            static_cast<double>(c[1]),
            static_cast<double>(c[2]),
            static_cast<double>(sigma_ * std::sqrt(std::max<Real>(variance, 0))),
            -static_cast<double>(k - wlo),
            static_cast<double>(whi - k)};
  }
  //! The end value: the mean of the tail (variance 1 / m; the one-sided quadratic's is 9 / m, a
  //! line's 4 / m, and both read a ringing tail worse) as long as it agrees with the shorter
  //! tails' (a tail that still moves keeps it short: it lags by up to about gamma sigma); up to
  //! half the window.
  LocalFit end_value() const {
    const std::size_t n = y_.size();
    return ici(y_[n - 1], sigma_, gamma_,
               [&](std::size_t i) {
                 const auto m =
                     std::max<std::size_t>(i + 1, std::llround(std::pow(std::sqrt(2.0), i)));
                 if (m > n / 2) return std::optional<LocalFit>();
                 return std::optional(local_fit(m_, n - m, n - 1, n - 1, 0));
               })
        .fit;
  }
  double sigma() const { return sigma_; }

 private:
  std::pair<std::size_t, std::size_t> window(std::size_t k, std::size_t i) const {
    const auto h = static_cast<std::size_t>(kHalfWidths[i]);
    return {k >= h ? k - h : 0, std::min(y_.size() - 1, k + h)};
  }
  std::span<const double> y_;
  PrefixMoments m_;
  double sigma_, gamma_;
  int cap_;
};

bool smoothable(std::span<const double> y, double sigma) {
  return sigma > 0.0 && std::isfinite(sigma) && y.size() >= 4 &&
         std::all_of(y.begin(), y.end(), [](double v) { return std::isfinite(v); });
}

}  // namespace

DenoisedSignal denoise(std::span<const double> y, const DenoiseOptions& options) {
  DenoisedSignal out{{y.begin(), y.end()}, std::vector<double>(y.size(), 0.0)};
  if (!smoothable(y, options.noise_std)) return out;
  const Smoother smoother(y, options);
  const std::size_t n = y.size();
  const auto keep = [&](std::size_t k, double value, double std_error) {
    out.y[k] = value;
    out.std_error[k] = std_error;
  };
  const auto keep_fit = [&](std::size_t k, const LocalFit& f) {
    keep(k, static_cast<double>(f.value),
         static_cast<double>(smoother.sigma() * std::sqrt(f.variance)));
  };
  const std::vector<std::size_t> width = smoother.widths(0, n - 1, options.degree);
  for (std::size_t k = 0; k < n; ++k) keep_fit(k, smoother.fit(k, width[k], options.degree));
  keep_fit(n - 1, smoother.end_value());
  // An overshoot beyond doubt reads the vertex of one quadratic: a line's estimate on a hump is
  // the window's mean, low by y'' h^2 / 6 (0.4 % of the step at the peak of a 2.5 % overshoot
  // at 1 % noise), which makes a loop read tamer than it is; the maximum of quadratics at every
  // sample would read high instead (the largest of many noisy values). The quadratic spans at
  // most half the hump's rise: a hump is a parabola only near its top, and a wider fit tilts
  // toward its slower side (+1.3 % of the step at 2.5 % overshoot; tests/test_noise.cpp); and
  // at least the line's own width there: a narrower one shares the noise that made that sample
  // the line's maximum (a sharp early peak on G1 read 9.4 % for 5.7 % at 3 % noise). Only
  // at a vertex inside the fit's window (a rising tail has none), and only there: the
  // quadratic's bulge past a monotone response's knee (DenoiseOptions::degree) has no peak.
  if (options.degree == 1)
    if (const auto hump = overshoot_hump(out, options.gamma)) {
      const LocalQuadratic q = smoother.quadratic(
          hump->peak, std::max(2, static_cast<int>(hump->rise / 2)), width[hump->peak]);
      const double x = q.c < 0.0 ? -q.b / (2.0 * q.c) : q.to + 1.0;
      if (x >= q.from && x <= q.to) keep(hump->peak, q.a + x * (q.b + x * q.c), q.std_error);
    }
  return out;
}

LocalQuadratic local_quadratic(std::span<const double> y, std::size_t k,
                               const DenoiseOptions& options) {
  if (!smoothable(y, options.noise_std) || k >= y.size())
    throw std::invalid_argument("local_quadratic: needs 4 finite samples, sigma > 0, k inside");
  return Smoother(y, options).quadratic(k);
}

std::optional<double> LocalQuadratic::crossing(double level) const {
  // a + b x + c x^2 = level, the root nearest x = 0 inside the window.
  std::optional<double> best;
  const auto consider = [&](double x) {
    if (std::isfinite(x) && x >= from && x <= to && (!best || std::abs(x) < std::abs(*best)))
      best = x;
  };
  const double d = a - level;
  if (std::abs(c) < 1e-300) {
    if (b != 0.0) consider(-d / b);
    return best;
  }
  const double disc = b * b - 4.0 * c * d;
  if (disc < 0.0) return best;
  const double r = std::sqrt(disc), q = -0.5 * (b + (b >= 0.0 ? r : -r));  // no cancellation
  consider(q / c);
  if (q != 0.0) consider(d / q);
  return best;
}

bool reaches_beyond_noise(const DenoisedSignal& d, std::size_t from, double level, double s,
                          double gamma) noexcept {
  for (std::size_t k = from; k < d.y.size(); ++k)
    if (s * (d.y[k] - level) > gamma * d.std_error[k]) return true;
  return false;
}

}  // namespace uslc
