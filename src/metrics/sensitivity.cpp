#include "uslc/metrics/sensitivity.hpp"

#include <algorithm>
#include <cmath>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

#include <Eigen/Dense>
#include <Eigen/Eigenvalues>

#include "uslc/metrics/evaluation.hpp"
#include "uslc/metrics/step_info.hpp"

namespace uslc {
namespace {

using Complex = std::complex<double>;
constexpr double kNan = std::numeric_limits<double>::quiet_NaN();
constexpr double kPi = 3.14159265358979323846;
constexpr const char* kName = "estimate_sensitivity_peak";
constexpr std::size_t kResync = 256;  // exact phasors every this many samples: no drift
constexpr double kEdgeMargin = 0.01;  // |S| at the band's top above 1 + this: the peak is above

[[noreturn]] void fail(const std::string& what) {
  throw std::invalid_argument(std::string(kName) + ": " + what);
}

std::string text(double v) {
  std::ostringstream s;
  s.precision(17);
  s << v;
  return s.str();
}

double sinc(double x) noexcept { return std::abs(x) < 1e-8 ? 1.0 - x * x / 6.0 : std::sin(x) / x; }

//! The step's samples from t0 on: y(t0) and the increments of y, on a uniform grid (h > 0) or
//! with their interval midpoints and lengths (h = 0).
struct Prepared {
  double y0 = 0.0;
  std::vector<double> dy;        //!< y[k+1] - y[k]
  std::vector<double> mid, len;  //!< non-uniform only: interval midpoint (from t0) and length
  double h = 0.0;                //!< uniform spacing, 0 if not uniform
  double mean_h = 0.0;
  double window = 0.0;           //!< t_last - t0
  std::vector<double> y;         //!< the samples from t0 on (y[0] = y(t0))
  std::vector<double> t;         //!< their times from t0
};

Prepared prepare(const SampledResponse& r, bool discrete) {
  require_samples(r.t, r.y, r.t0, kName);
  if (!r.u.empty() && r.u.size() != r.t.size())
    fail("u has " + std::to_string(r.u.size()) + " samples but t has " +
         std::to_string(r.t.size()));
  if (!std::isfinite(r.amplitude) || r.amplitude == 0.0)
    fail("amplitude must be finite and nonzero, got " + text(r.amplitude));
  const std::size_t n = r.t.size();
  const double spacing = (r.t.back() - r.t.front()) / static_cast<double>(n - 1);
  const double snap = 1e-9 * spacing;
  if (r.t0 < r.t.front() - snap)
    fail("t0 = " + text(r.t0) + " is before the first sample t = " + text(r.t.front()) +
         " (the loop must be seen at rest up to the step)");
  std::size_t k0 = 0;
  while (k0 < n && r.t[k0] < r.t0 - snap) ++k0;
  Prepared p;
  if (std::abs(r.t[k0] - r.t0) > snap) {  // t0 between samples: start with y(t0) interpolated
    if (discrete) fail("t0 = " + text(r.t0) + " is not on the sample grid (discrete time)");
    const double f = (r.t0 - r.t[k0 - 1]) / (r.t[k0] - r.t[k0 - 1]);
    p.t.push_back(0.0);
    p.y.push_back(r.y[k0 - 1] + f * (r.y[k0] - r.y[k0 - 1]));
  }
  for (std::size_t k = k0; k < n; ++k) {
    p.t.push_back(r.t[k] - r.t0);
    p.y.push_back(r.y[k]);
  }
  if (!p.t.empty()) p.t.front() = 0.0;
  const std::size_t m = p.t.size();
  p.y0 = p.y.front();
  p.window = m > 1 ? p.t.back() : 0.0;
  if (m < 2) return p;
  p.mean_h = p.window / static_cast<double>(m - 1);
  bool uniform = true;
  for (std::size_t k = 1; k < m && uniform; ++k)
    uniform = std::abs((p.t[k] - p.t[k - 1]) - p.mean_h) <= 1e-9 * p.mean_h;
  if (!uniform && discrete) fail("discrete time needs uniformly spaced samples from t0 on");
  p.dy.resize(m - 1);
  for (std::size_t k = 0; k + 1 < m; ++k) p.dy[k] = p.y[k + 1] - p.y[k];
  if (uniform) {
    p.h = p.mean_h;
  } else {
    p.mid.resize(m - 1);
    p.len.resize(m - 1);
    for (std::size_t k = 0; k + 1 < m; ++k) {
      p.mid[k] = 0.5 * (p.t[k] + p.t[k + 1]);
      p.len[k] = p.t[k + 1] - p.t[k];
    }
  }
  return p;
}

//! acc[i] = sum_k d[k] e^{-j w_i k h}, by phasor rotation across all frequencies at once (the
//! inner loop over frequencies vectorizes), resynchronised exactly every kResync samples.
#if defined(__x86_64__) && defined(__GNUC__) && !defined(__clang__) && !defined(__SANITIZE_ADDRESS__)
__attribute__((target_clones("avx2", "default")))
#endif
void accumulate_uniform(const double* __restrict d, std::size_t n, double h,
                        const double* __restrict w, std::size_t f, double* __restrict ar,
                        double* __restrict ai, double* __restrict zr, double* __restrict zi,
                        double* __restrict rr, double* __restrict ri) {
  for (std::size_t i = 0; i < f; ++i) {
    rr[i] = std::cos(w[i] * h);
    ri[i] = -std::sin(w[i] * h);
    ar[i] = 0.0;
    ai[i] = 0.0;
  }
  for (std::size_t start = 0; start < n; start += kResync) {
    const double t = static_cast<double>(start) * h;
    for (std::size_t i = 0; i < f; ++i) {
      zr[i] = std::cos(w[i] * t);
      zi[i] = -std::sin(w[i] * t);
    }
    const std::size_t end = std::min(n, start + kResync);
    for (std::size_t k = start; k < end; ++k) {
      const double dk = d[k];
      for (std::size_t i = 0; i < f; ++i) {
        ar[i] += dk * zr[i];
        ai[i] += dk * zi[i];
        const double nr = zr[i] * rr[i] - zi[i] * ri[i];
        const double ni = zr[i] * ri[i] + zi[i] * rr[i];
        zr[i] = nr;
        zi[i] = ni;
      }
    }
  }
}

//! The increments of y past the window, modelled on its tail as d[k] = sum_i c_i z_i^(k - f)
//! (k = increment index, f the first fitted one; the modes come in conjugate pairs, so the sum
//! is real).
struct TailModel {
  std::vector<std::pair<Complex, Complex>> modes;  //!< (c_i, z_i), |z_i| < 1
  std::vector<Complex> at_end;                     //!< c_i z_i^(from - f)
  std::size_t from = 0;                            //!< the first increment past the window
  bool empty() const noexcept { return modes.empty(); }
  //! sum_{k >= from} d[k] e^{-j w k h}: a geometric series per mode.
  Complex extension(double w, double h) const {
    const Complex q = std::polar(1.0, -w * h);
    Complex sum = 0.0;
    for (std::size_t i = 0; i < modes.size(); ++i) sum += at_end[i] / (1.0 - modes[i].second * q);
    return sum * std::polar(1.0, -w * h * static_cast<double>(from));
  }
};

//! Fits `order` modes to the increments d[first, n) (Prony: linear prediction by least squares,
//! the roots of its polynomial, then the amplitudes). Empty unless the modes explain the
//! increments to 10 % rms and every root decays (|z| < 1); growing is set when they fit but a
//! root does not decay.
TailModel fit_modes(const std::vector<double>& d, std::size_t first, int order, bool& growing) {
  TailModel model;
  const std::size_t n = d.size();
  const auto p = static_cast<Eigen::Index>(order);
  if (n < first + 8 * static_cast<std::size_t>(order)) return model;
  // Least squares on at most kFitRows rows, evenly spread (each row keeps its consecutive lags):
  // as exact for modes that fit, and it runs after every unsettled experiment.
  constexpr std::size_t kFitRows = 256;
  const std::size_t available = n - first - static_cast<std::size_t>(p);
  const std::size_t stride = (available + kFitRows - 1) / kFitRows;
  const auto rows = static_cast<Eigen::Index>((available + stride - 1) / stride);
  Eigen::MatrixXd lag(rows, p);
  Eigen::VectorXd next(rows);
  for (Eigen::Index r = 0; r < rows; ++r) {
    const std::size_t k = first + static_cast<std::size_t>(p) + static_cast<std::size_t>(r) * stride;
    next(r) = -d[k];
    for (Eigen::Index j = 0; j < p; ++j) lag(r, j) = d[k - 1 - static_cast<std::size_t>(j)];
  }
  const Eigen::VectorXd a = lag.householderQr().solve(next);
  if (!a.allFinite()) return model;
  Eigen::MatrixXd companion = Eigen::MatrixXd::Zero(p, p);
  companion.row(0) = -a.transpose();
  for (Eigen::Index j = 1; j < p; ++j) companion(j, j - 1) = 1.0;
  const Eigen::VectorXcd z = Eigen::EigenSolver<Eigen::MatrixXd>(companion, false).eigenvalues();
  bool decaying = z.allFinite();
  for (Eigen::Index i = 0; i < p && decaying; ++i) decaying = std::abs(z(i)) < 1.0 - 1e-9;
  // Amplitudes on every stride-th increment, d[first + e] ~ sum_i c_i z_i^e; then the fit
  // test over all of them.
  const std::size_t samples = n - first;
  const auto fit_rows = static_cast<Eigen::Index>((samples + stride - 1) / stride);
  Eigen::MatrixXcd vandermonde(fit_rows, p);
  Eigen::VectorXcd data(fit_rows);
  Eigen::RowVectorXcd power = Eigen::RowVectorXcd::Ones(p);
  for (std::size_t e = 0; e < samples; ++e) {
    if (e % stride == 0) {
      const auto r = static_cast<Eigen::Index>(e / stride);
      data(r) = d[first + e];
      vandermonde.row(r) = power;
    }
    power = power.cwiseProduct(z.transpose());
  }
  // A mode that grows beyond doubles over the window: nothing to fit.
  if (!vandermonde.allFinite() || !power.allFinite()) return model;
  const Eigen::VectorXcd c = vandermonde.householderQr().solve(data);
  if (!c.allFinite()) return model;
  double residual = 0.0, energy = 0.0;
  power.setOnes();
  for (std::size_t e = 0; e < samples; ++e) {
    residual += std::norm(d[first + e] - (power * c)(0));
    energy += d[first + e] * d[first + e];
    power = power.cwiseProduct(z.transpose());
  }
  if (!(residual <= 0.01 * energy)) return model;
  if (!decaying) {
    growing = true;
    return model;
  }
  for (Eigen::Index i = 0; i < p; ++i) {
    model.modes.emplace_back(c(i), z(i));
    model.at_end.push_back(c(i) * power(i));  // power = z^samples = z^(n - first)
  }
  model.from = n;
  return model;
}

//! Four modes where they fit (two resonances, or one and a creep), else two. growing: the
//! modes that fit include one that does not decay.
TailModel fit_tail(const std::vector<double>& d, std::size_t first, bool& growing) {
  TailModel model = fit_modes(d, first, 4, growing);
  return model.empty() ? fit_modes(d, first, 2, growing) : model;
}

struct Evaluator {
  const Prepared& p;
  const SensitivityOptions& o;
  double amplitude;
  bool discrete;
  bool weighted;
  std::vector<double> ar, ai, zr, zi, rr, ri;
  TailModel tail = {};  //!< y past the window (empty: held at its last sample)

  //! S at the frequencies w (> 0).
  void evaluate(std::span<const double> w, std::span<Complex> out) {
    const std::size_t f = w.size();
    for (auto* v : {&ar, &ai, &zr, &zi, &rr, &ri}) v->resize(f);
    if (p.h > 0.0) {
      accumulate_uniform(p.dy.data(), p.dy.size(), p.h, w.data(), f, ar.data(), ai.data(),
                         zr.data(), zi.data(), rr.data(), ri.data());
    } else {  // non-uniform: each interval's increment at its midpoint, times its sinc
      for (std::size_t i = 0; i < f; ++i) {
        Complex acc = 0.0;
        for (std::size_t k = 0; k < p.dy.size(); ++k)
          acc += p.dy[k] * sinc(0.5 * w[i] * p.len[k]) * std::polar(1.0, -w[i] * p.mid[k]);
        ar[i] = acc.real();
        ai[i] = acc.imag();
      }
    }
    for (std::size_t i = 0; i < f; ++i) {
      const double x = w[i] * p.h;
      Complex acc(ar[i], ai[i]);
      if (!tail.empty()) acc += tail.extension(w[i], p.h);
      // Kernel of the k-th increment relative to e^{-jwkh}: linear interpolation integrates
      // to e^{-jx/2} sinc(x/2); the discrete sequence puts it one sample later, e^{-jx}.
      if (p.h > 0.0) acc *= discrete ? std::polar(1.0, -x) : sinc(0.5 * x) * std::polar(1.0, -0.5 * x);
      const Complex dy = p.y0 + acc;
      Complex ratio = 1.0;
      if (weighted) ratio = o.path_ratio(w[i], p.h);
      out[i] = 1.0 - ratio * dy / amplitude;
    }
  }
};

bool all_finite(std::span<const double> v) {
  return std::all_of(v.begin(), v.end(), [](double x) { return std::isfinite(x); });
}

bool weighted_setpoint(const SensitivityOptions& o) { return static_cast<bool>(o.path_ratio); }

}  // namespace

std::string_view to_string(SensitivityIssue issue) noexcept {
  switch (issue) {
    case SensitivityIssue::none: return "none";
    case SensitivityIssue::diverged: return "diverged";
    case SensitivityIssue::too_short: return "too short";
    case SensitivityIssue::not_at_rest: return "not at rest at t0";
    case SensitivityIssue::not_settled: return "not settled";
    case SensitivityIssue::saturated: return "saturated";
    case SensitivityIssue::peak_at_edge: return "peak above the usable band";
    case SensitivityIssue::noise_limited: return "band limited by noise";
  }
  return "unknown";
}

void SensitivityOptions::validate() const {
  const auto bad = [](const std::string& what, double v) {
    throw std::invalid_argument("SensitivityOptions: " + what + ", got " + text(v));
  };
  if (points_per_decade < 1) bad("points_per_decade must be >= 1", points_per_decade);
  if (!(rise_multiple > 0.0) || !std::isfinite(rise_multiple))
    bad("rise_multiple must be finite and > 0", rise_multiple);
  if (!(nyquist_fraction > 0.0 && nyquist_fraction <= 1.0))
    bad("nyquist_fraction must be in (0, 1]", nyquist_fraction);
  if (!(noise_limit > 0.0)) bad("noise_limit must be > 0", noise_limit);
  if (!(required_rise_multiple >= 0.0)) bad("required_rise_multiple must be >= 0", required_rise_multiple);
  if (!(settle_tolerance > 0.0)) bad("settle_tolerance must be > 0", settle_tolerance);
  if (!(settle_fraction > 0.0 && settle_fraction <= 1.0))
    bad("settle_fraction must be in (0, 1]", settle_fraction);
  if (std::isnan(u_min) || std::isnan(u_max) || !(u_min <= u_max))
    bad("u_min must be <= u_max (u_max", u_max);
}

void estimate_sensitivity(const SampledResponse& response, const SensitivityOptions& options,
                          std::span<const double> w, std::span<std::complex<double>> out) {
  options.validate();
  if (w.size() != out.size())
    fail("w has " + std::to_string(w.size()) + " frequencies but out has " +
         std::to_string(out.size()));
  for (double x : w)
    if (!(x > 0.0) || !std::isfinite(x)) fail("frequencies must be finite and > 0, got " + text(x));
  const bool discrete = options.time == SensitivityTime::discrete;
  const Prepared p = prepare(response, discrete);
  if (p.dy.empty()) fail("no interval after t0");
  Evaluator ev{p, options, response.amplitude, discrete, weighted_setpoint(options), {}, {}, {}, {}, {}, {}};
  ev.evaluate(w, out);
}

SensitivityEstimate estimate_sensitivity_peak(const SampledResponse& response,
                                              const SensitivityOptions& options) {
  options.validate();
  const bool discrete = options.time == SensitivityTime::discrete;
  const Prepared p = prepare(response, discrete);
  const double a = response.amplitude;
  SensitivityEstimate out;
  out.peak = kNan;
  out.frequency = kNan;
  const auto refuse = [&](SensitivityIssue issue) {
    out.issue = issue;
    out.reliable = false;
    out.peak = kNan;
    out.frequency = kNan;
    return out;
  };
  if (response.diverged || !all_finite(response.y) || !all_finite(response.u))
    return refuse(SensitivityIssue::diverged);
  if (p.y.size() < 8) return refuse(SensitivityIssue::too_short);
  const bool limited = std::isfinite(options.u_min) || std::isfinite(options.u_max);
  if (limited) {
    for (double u : response.u) {
      const double tol_hi = 1e-9 * std::max(1.0, std::abs(options.u_max));
      const double tol_lo = 1e-9 * std::max(1.0, std::abs(options.u_min));
      if (u >= options.u_max - tol_hi || u <= options.u_min + tol_lo)
        return refuse(SensitivityIssue::saturated);
    }
  }

  // Tail: settling and the noise level (second differences: 6 sigma^2 for white noise, ~0 for
  // a smooth settled signal).
  const std::size_t m = p.y.size();
  const double y_end = p.y.back();
  const double tail_start = p.window * (1.0 - options.settle_fraction);
  std::size_t first_tail = m - 1;
  while (first_tail > 0 && p.t[first_tail - 1] >= tail_start) --first_tail;
  first_tail = std::min(first_tail, m - 4);
  double dev = 0.0, dd2 = 0.0;
  for (std::size_t k = first_tail; k < m; ++k) {
    dev = std::max(dev, std::abs(p.y[k] - y_end));
    if (k >= first_tail + 2) {
      const double d2 = p.y[k] - 2.0 * p.y[k - 1] + p.y[k - 2];
      dd2 += d2 * d2;
    }
  }
  out.tail_deviation = dev / std::abs(a);
  out.noise = std::sqrt(dd2 / (6.0 * static_cast<double>(m - first_tail - 2)));
  // Creeping: y never turns back by more than a tenth of the deviation (or the noise) from its
  // running extreme over the tail.
  const double turn = std::max(0.1 * dev, 4.0 * out.noise);
  int direction = 0;
  double extreme = p.y[first_tail];
  for (std::size_t k = first_tail + 1; k < m && out.tail_creeping; ++k) {
    const double v = p.y[k];
    if (direction == 0) {
      if (std::abs(v - extreme) > turn) direction = v > extreme ? 1 : -1, extreme = v;
    } else if ((v - extreme) * direction > 0.0) {
      extreme = v;
    } else {
      out.tail_creeping = std::abs(v - extreme) <= turn;
    }
  }

  // The band.
  const double h = p.mean_h;
  const double w_lo = 1.0 / p.window;
  double w_hi = options.nyquist_fraction * kPi / h;
  const double rise = y_end - p.y0;
  double required = 0.0;  // the band a peak may need [rad/s]
  if (rise != 0.0) {
    std::size_t k10 = m, k90 = m;
    for (std::size_t k = 0; k < m && k90 == m; ++k) {
      const double f = (p.y[k] - p.y0) / rise;
      if (k10 == m && f >= 0.1) k10 = k;
      if (f >= 0.9) k90 = k;
    }
    if (k90 < m) {
      const double tr = std::max(p.t[k90] - p.t[k10], h);
      w_hi = std::min(w_hi, options.rise_multiple / tr);
      required = std::min(w_hi, options.required_rise_multiple / tr);
    }
  }
  bool noise_limited = false;
  // rms noise in |S| at w: sigma sqrt(n) |1 - e^{-jwh}| / |A| (times the kernel, <= 1).
  const double budget = options.noise_limit * std::abs(a) /
                        (2.0 * out.noise * std::sqrt(static_cast<double>(m)));
  if (budget < 1.0 && 2.0 * std::asin(budget) / h < w_hi) {
    w_hi = 2.0 * std::asin(budget) / h;
    noise_limited = w_hi < required;
  }
  w_hi = std::max(w_hi, 2.0 * w_lo);
  out.w_min = w_lo;
  out.w_max = w_hi;

  // The log grid.
  const double decades = std::log10(w_hi / w_lo);
  const int points = std::max(2, static_cast<int>(std::ceil(decades * options.points_per_decade)) + 1);
  std::vector<double> w(static_cast<std::size_t>(points));
  for (int i = 0; i < points; ++i)
    w[static_cast<std::size_t>(i)] = w_lo * std::pow(w_hi / w_lo, static_cast<double>(i) / (points - 1));
  std::vector<Complex> s(w.size());
  Evaluator ev{p, options, a, discrete, weighted_setpoint(options), {}, {}, {}, {}, {}, {}};
  if (out.tail_deviation > options.settle_tolerance && p.h > 0.0) {
    // Unsettled: continue y past the window with the modes of its last two fifths.
    const double fit_start = p.window * (1.0 - 2.0 * options.settle_fraction);
    std::size_t k = p.dy.size();
    while (k > 0 && p.t[k - 1] >= fit_start) --k;
    ev.tail = fit_tail(p.dy, k, out.tail_growing);
    out.tail_extrapolated = !ev.tail.empty();
    if (out.tail_extrapolated) out.tail_growing = false;
  }
  ev.evaluate(w, s);
  std::size_t best = 0;
  for (std::size_t i = 0; i < s.size(); ++i) {
    if (!std::isfinite(std::abs(s[i]))) return refuse(SensitivityIssue::diverged);
    if (std::abs(s[i]) > std::abs(s[best])) best = i;
  }
  // Refinement of the largest local maxima (sharp ripples, e.g. of a delay, hide between grid
  // points): two passes of a fine local grid, all maxima in one batched evaluation each.
  double peak = std::abs(s[best]), at = w[best];
  std::vector<std::size_t> local;
  for (std::size_t i = 1; i + 1 < s.size(); ++i)
    if (std::abs(s[i]) >= std::abs(s[i - 1]) && std::abs(s[i]) >= std::abs(s[i + 1]) &&
        std::abs(s[i]) >= 0.7 * peak)
      local.push_back(i);
  std::sort(local.begin(), local.end(),
            [&](std::size_t x, std::size_t y) { return std::abs(s[x]) > std::abs(s[y]); });
  if (local.size() > 4) local.resize(4);
  std::vector<double> centre, fine;
  std::vector<Complex> fine_s;
  for (const std::size_t i : local) centre.push_back(w[i]);
  // A continued tail's slowly decaying mode is a resonance sharper than the grid (its half-width,
  // the decay rate, below a tenth of its frequency): look there too.
  for (const auto& [c, z] : ev.tail.modes) {
    const double wz = std::arg(z) / p.h, decay = -std::log(std::abs(z)) / p.h;
    if (wz > w_lo && wz < w_hi && decay < 0.1 * wz) centre.push_back(wz);
  }
  double half = std::log(w[1] / w[0]);  // bracket half-width in log w: one grid step
  for (int pass = 0; pass < 3 && !centre.empty(); ++pass) {
    constexpr int kFine = 8;
    fine.clear();
    for (const double c : centre)
      for (int j = 0; j <= kFine; ++j)
        fine.push_back(c * std::exp(half * (2.0 * j / kFine - 1.0)));
    fine_s.resize(fine.size());
    ev.evaluate(fine, fine_s);
    for (std::size_t m = 0; m < centre.size(); ++m) {
      std::size_t arg = m * (kFine + 1);
      for (std::size_t j = arg; j < (m + 1) * (kFine + 1); ++j)
        if (std::abs(fine_s[j]) > std::abs(fine_s[arg])) arg = j;
      centre[m] = fine[arg];
      if (std::abs(fine_s[arg]) > peak) peak = std::abs(fine_s[arg]), at = fine[arg];
    }
    half *= 2.0 / kFine;
  }
  out.frequency = at;
  // Continuous time: |S| -> 1 as w -> inf for a strictly proper loop, so the supremum is at
  // least 1 (P control of a first-order plant approaches it from below). A digital loop's S_d
  // has no such limit.
  const bool at_edge = best + 1 == w.size();
  if (!discrete) peak = std::max(peak, 1.0);

  const double tol = options.settle_tolerance;
  if (std::abs(p.y0) > tol * std::abs(a)) return refuse(SensitivityIssue::not_at_rest);
  out.peak = peak;
  if (out.tail_deviation > tol) {
    // The window's transform with y continued by its tail's modes, or held from its end: an
    // approximation (a ringing tail's resonance shows, a creeping one changes |S| little),
    // never a reliable number.
    out.issue = SensitivityIssue::not_settled;
    out.reliable = false;
    return out;
  }
  if ((at_edge && peak > 1.0 + kEdgeMargin) || noise_limited) {  // a lower bound only
    out.issue = noise_limited ? SensitivityIssue::noise_limited : SensitivityIssue::peak_at_edge;
    out.reliable = false;
    return out;
  }
  out.issue = SensitivityIssue::none;
  out.reliable = true;
  return out;
}

}  // namespace uslc
