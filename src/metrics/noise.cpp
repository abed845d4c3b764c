#include "uslc/metrics/noise.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <optional>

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

//! The half-widths tried, about sqrt(2) apart.
constexpr std::array<int, 16> kHalfWidths = {1, 2, 3, 4, 6, 8, 11, 16, 23, 32, 45, 64, 91, 128, 181, 256};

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
    window.assign(v.begin() + static_cast<std::ptrdiff_t>(lo), v.begin() + static_cast<std::ptrdiff_t>(hi) + 1);
    const auto mid = window.begin() + static_cast<std::ptrdiff_t>(window.size() / 2);
    std::nth_element(window.begin(), mid, window.end());
    out[k] = *mid;
  }
  return out;
}

}  // namespace

DenoisedSignal denoise(std::span<const double> y, const DenoiseOptions& options) {
  DenoisedSignal out{{y.begin(), y.end()}, std::vector<double>(y.size(), 0.0)};
  const double sigma = options.noise_std;
  if (!(sigma > 0.0 && std::isfinite(sigma)) || y.size() < 4) return out;
  if (!std::all_of(y.begin(), y.end(), [](double v) { return std::isfinite(v); })) return out;
  const PrefixMoments moments(y);
  const std::size_t n = y.size();
  const int cap = std::min(options.max_half_width, static_cast<int>(n / 4));
  const auto keep = [&](std::size_t k, const LocalFit& f) {
    out.y[k] = static_cast<double>(f.value);
    out.std_error[k] = static_cast<double>(sigma * std::sqrt(f.variance));
  };
  const auto fit_at = [&](std::size_t k, std::size_t i) {
    const auto h = static_cast<std::size_t>(kHalfWidths[i]);
    return local_fit(moments, k >= h ? k - h : 0, std::min(n - 1, k + h), k, options.degree);
  };
  std::vector<std::size_t> width(n);
  for (std::size_t k = 0; k < n; ++k) {
    width[k] = ici(y[k], sigma, options.gamma, [&](std::size_t i) {
                 if (i == kHalfWidths.size() || (i > 0 && kHalfWidths[i] > cap))
                   return std::optional<LocalFit>();
                 return std::optional(fit_at(k, i));
               }).index;
  }
  width = median_filtered(width, 8);
  for (std::size_t k = 0; k < n; ++k) keep(k, fit_at(k, width[k]));
  // The end value, which the error and the overshoot read: the mean of the tail (variance
  // 1 / m; the one-sided quadratic's is 9 / m, a line's 4 / m, and both read a ringing tail
  // worse) as long as it agrees with the shorter tails' (a tail that still moves keeps it
  // short: it lags by up to about gamma sigma); up to half the window.
  keep(n - 1, ici(y[n - 1], sigma, options.gamma, [&](std::size_t i) {
    const auto m = std::max<std::size_t>(i + 1, std::llround(std::pow(std::sqrt(2.0), i)));
    if (m > n / 2) return std::optional<LocalFit>();
    return std::optional(local_fit(moments, n - m, n - 1, n - 1, 0));
  }).fit);
  return out;
}

bool reaches_beyond_noise(const DenoisedSignal& d, std::size_t from, double level, double s,
                          double gamma) noexcept {
  for (std::size_t k = from; k < d.y.size(); ++k)
    if (s * (d.y[k] - level) > gamma * d.std_error[k]) return true;
  return false;
}

}  // namespace uslc
