#include "uslc/analysis/loop_margins.hpp"

#include <algorithm>
#include <cmath>
#include <complex>
#include <functional>
#include <limits>
#include <numbers>
#include <stdexcept>

#include "uslc/analysis/loop_sensitivity.hpp"
#include "uslc/experiment/step_experiment.hpp"
#include "uslc/plant/state_space.hpp"

namespace uslc {
namespace {

using Complex = std::complex<double>;
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr int kPointsPerDecade = 400;

double finite_or_zero(double v) { return std::isfinite(v) ? v : 0.0; }

//! Roots of a polynomial (descending coefficients) as the eigenvalues of its companion matrix.
Eigen::VectorXcd roots(const std::vector<double>& p) {
  const int n = static_cast<int>(p.size()) - 1;
  if (n < 1) return {};
  Eigen::MatrixXd companion = Eigen::MatrixXd::Zero(n, n);
  for (int j = 0; j < n; ++j) companion(0, j) = -p[static_cast<std::size_t>(j) + 1] / p[0];
  for (int i = 1; i < n; ++i) companion(i, i - 1) = 1.0;
  return companion.eigenvalues();
}

//! The corner frequencies of the loop: nonzero poles and zeros, 1/L, N, Ki/Kp and Kp/Kd.
std::vector<double> corners(const TransferFunction& g, const PidGains& k) {
  std::vector<double> out;
  for (const auto* p : {&g.num, &g.den}) {
    const Eigen::VectorXcd r = roots(*p);
    for (Eigen::Index i = 0; i < r.size(); ++i)
      if (std::abs(r[i]) > 1e-9) out.push_back(std::abs(r[i]));
  }
  if (g.delay > 0.0) out.push_back(1.0 / g.delay);
  if (k.kd != 0.0) out.push_back(k.n);
  if (k.kp != 0.0 && k.ki != 0.0) out.push_back(std::abs(k.ki / k.kp));
  if (k.kp != 0.0 && k.kd != 0.0) out.push_back(std::abs(k.kp / k.kd));
  if (out.empty()) out.push_back(1.0);
  return out;
}

//! The model with its delay replaced by kDelaySections all-pass sections (a - s)/(a + s),
//! a = 2 kDelaySections / L, in series before it: section i is x' = -a x + v, out = 2 a x - v.
StateSpace delay_free_realisation(const TransferFunction& g) {
  StateSpace plant = to_state_space(g);
  plant.delay = 0.0;
  if (g.delay <= 0.0) return plant;
  const int k = kDelaySections, np = plant.states();
  const double a = 2.0 * k / g.delay;
  Eigen::MatrixXd ad = Eigen::MatrixXd::Zero(k, k);
  Eigen::VectorXd bd = Eigen::VectorXd::Zero(k);
  Eigen::RowVectorXd out = Eigen::RowVectorXd::Zero(k);  // the cascade's output = out x + dd u
  double dd = 1.0;
  for (int i = 0; i < k; ++i) {  // section i's input is the output so far
    ad.row(i) += out;
    bd[i] = dd;
    ad(i, i) -= a;
    out = 2.0 * a * Eigen::RowVectorXd::Unit(k, i) - out;
    dd = -dd;
  }
  StateSpace series;
  series.a = Eigen::MatrixXd::Zero(k + np, k + np);
  series.a.topLeftCorner(k, k) = ad;
  series.a.bottomLeftCorner(np, k) = plant.b * out;
  series.a.bottomRightCorner(np, np) = plant.a;
  series.b = Eigen::MatrixXd::Zero(k + np, 1);
  series.b.topRows(k) = bd;
  series.b.bottomRows(np) = plant.b * dd;
  series.c = Eigen::MatrixXd::Zero(1, k + np);
  series.c.rightCols(np) = plant.c;
  series.d = Eigen::MatrixXd::Zero(1, 1);
  return series;
}

//! The w in [lo, hi] where f changes sign, by bisection on a log scale.
double bisect(const std::function<double(double)>& f, double lo, double hi) {
  const bool lo_negative = f(lo) < 0.0;
  for (int i = 0; i < 100 && hi > lo * (1.0 + 1e-12); ++i) {
    const double mid = std::sqrt(lo * hi);
    ((f(mid) < 0.0) == lo_negative ? lo : hi) = mid;
  }
  return std::sqrt(lo * hi);
}

struct Grid {
  std::vector<double> w;
  std::vector<Complex> l;
};

Grid loop_on_grid(const TransferFunction& g, const PidGains& k, double w_min, double w_max) {
  const auto points = static_cast<int>(std::ceil(std::log10(w_max / w_min) * kPointsPerDecade));
  Grid grid;
  for (int i = 0; i <= points; ++i) {
    const double w = w_min * std::pow(w_max / w_min, static_cast<double>(i) / points);
    grid.w.push_back(w);
    grid.l.push_back(frequency_response(k, w) * frequency_response(g, w));
  }
  return grid;
}

void find_crossings(const TransferFunction& g, const PidGains& k, const Grid& grid,
                    LoopMargins& out) {
  const auto loop = [&](double w) { return frequency_response(k, w) * frequency_response(g, w); };
  const auto imag = [&](double w) { return loop(w).imag(); };
  const auto log_gain = [&](double w) { return std::log(std::abs(loop(w))); };
  out.gain_margin = out.phase_margin = out.delay_margin = kInf;
  out.phase_crossover = out.gain_crossover = kNaN;
  for (std::size_t i = 1; i < grid.w.size(); ++i) {
    const Complex a = grid.l[i - 1], b = grid.l[i];
    if (!std::isfinite(std::abs(a)) || !std::isfinite(std::abs(b))) continue;
    if ((a.imag() < 0.0) != (b.imag() < 0.0) && (a.real() < 0.0 || b.real() < 0.0)) {
      const double w = bisect(imag, grid.w[i - 1], grid.w[i]);
      const double gm = -1.0 / loop(w).real();
      if (gm > 0.0 && std::abs(std::log(gm)) < std::abs(std::log(out.gain_margin))) {
        out.gain_margin = gm;
        out.phase_crossover = w;
      }
    }
    if ((std::abs(a) < 1.0) != (std::abs(b) < 1.0)) {
      const double w = bisect(log_gain, grid.w[i - 1], grid.w[i]);
      const double pm = std::arg(-loop(w)) * 180.0 / std::numbers::pi;
      if (std::abs(pm) < std::abs(out.phase_margin)) {
        out.phase_margin = pm;
        out.gain_crossover = w;
      }
      out.delay_margin = std::min(out.delay_margin, std::max(pm, 0.0) * std::numbers::pi / 180.0 / w);
    }
  }
}

//! The maximum of f over [lo, hi] (log scale) by golden-section search: a sharp resonance
//! peaks between grid points.
double refine_maximum(const std::function<double(double)>& f, double lo, double hi, double& at) {
  const double r = (std::sqrt(5.0) - 1.0) / 2.0;
  double a = std::log(lo), b = std::log(hi);
  double x1 = b - r * (b - a), x2 = a + r * (b - a);
  double f1 = f(std::exp(x1)), f2 = f(std::exp(x2));
  for (int i = 0; i < 80 && b - a > 1e-12; ++i) {
    if (f1 < f2) {
      a = x1, x1 = x2, f1 = f2, x2 = a + r * (b - a), f2 = f(std::exp(x2));
    } else {
      b = x2, x2 = x1, f2 = f1, x1 = b - r * (b - a), f1 = f(std::exp(x1));
    }
  }
  at = std::exp((a + b) / 2.0);
  return f(at);
}

void find_peaks(const TransferFunction& g, const PidGains& k, const Grid& grid, LoopMargins& out) {
  const auto loop = [&](double w) { return frequency_response(k, w) * frequency_response(g, w); };
  const auto s = [&](double w) { return finite_or_zero(std::abs(1.0 / (1.0 + loop(w)))); };
  const auto t = [&](double w) { return finite_or_zero(std::abs(loop(w) / (1.0 + loop(w)))); };
  std::vector<double> ss, ts;
  for (std::size_t i = 0; i < grid.w.size(); ++i) {
    ss.push_back(finite_or_zero(std::abs(1.0 / (1.0 + grid.l[i]))));
    ts.push_back(finite_or_zero(std::abs(grid.l[i] / (1.0 + grid.l[i]))));
  }
  for (std::size_t i = 0; i < grid.w.size(); ++i) {
    const std::size_t lo = i == 0 ? 0 : i - 1, hi = std::min(i + 1, grid.w.size() - 1);
    double at = grid.w[i];
    if (ss[i] >= ss[lo] && ss[i] >= ss[hi] && ss[i] > 0.0) {  // a local maximum of |S|
      const double peak = std::max(ss[i], refine_maximum(s, grid.w[lo], grid.w[hi], at));
      if (peak > out.ms) {
        out.ms = peak;
        out.ms_frequency = peak == ss[i] ? grid.w[i] : at;
      }
    }
    if (ts[i] >= ts[lo] && ts[i] >= ts[hi] && ts[i] > 0.0)
      out.mt = std::max({out.mt, ts[i], refine_maximum(t, grid.w[lo], grid.w[hi], at)});
  }
}

}  // namespace

LoopMargins loop_margins(const TransferFunction& model, const PidGains& gains) {
  PidSettings pid;
  pid.gains = gains;
  pid.validate();
  if (!model.strictly_proper())
    throw std::invalid_argument(
        "margins: the model must be strictly proper (deg num < deg den), as in a closed-loop "
        "experiment");
  LoopMargins out;
  const std::vector<double> c = corners(model, gains);
  out.w_min = 1e-3 * *std::min_element(c.begin(), c.end());
  out.w_max = 1e3 * *std::max_element(c.begin(), c.end());
  // A high gain moves the crossover beyond every corner: widen until |L| is well below 1.
  const auto gain_at = [&](double w) {
    return std::abs(frequency_response(gains, w) * frequency_response(model, w));
  };
  for (int i = 0; i < 12 && gain_at(out.w_max) > 0.1; ++i) out.w_max *= 10.0;
  const Grid grid = loop_on_grid(model, gains, out.w_min, out.w_max);
  find_crossings(model, gains, grid, out);
  find_peaks(model, gains, grid, out);
  out.stable = closed_loop_stable(model, gains);
  if (!out.stable) out.delay_margin = 0.0;
  return out;
}

bool closed_loop_stable(const TransferFunction& g, const PidGains& k) {
  PidSettings pid;
  pid.gains = k;
  const Eigen::VectorXcd poles = closed_loop_state_space(delay_free_realisation(g), pid).a.eigenvalues();
  for (Eigen::Index i = 0; i < poles.size(); ++i)
    if (!(poles[i].real() < 0.0)) return false;
  return true;
}

double to_decibels(double gain_margin) { return 20.0 * std::log10(gain_margin); }

}  // namespace uslc
