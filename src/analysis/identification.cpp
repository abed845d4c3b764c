#include "uslc/analysis/identification.hpp"

#include <nlopt.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>
#include <vector>

#include <Eigen/Eigenvalues>
#include <boost/math/distributions/chi_squared.hpp>

#include "uslc/plant/state_space.hpp"

namespace uslc {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr int kShape = 4;  // L / T0, ln(w T0), ln zeta, ln(T3 / T0)
using Shape = std::array<double, kShape>;
// The search box of the shape; L at most two time scales (the cases' window is 15).
constexpr Shape kLow = {0.0, -3.0, -3.5, -6.9};   // w T0 >= 0.05, zeta >= 0.03, T3 >= 1e-3 T0
constexpr Shape kHigh = {2.0, 3.9, 2.3, 4.6};     // w T0 <= 50, zeta <= 10, T3 <= 100 T0

//! One usable response: the plant input as it acts over each sample and the output.
struct Record {
  std::vector<double> v, y;
  double ts = 0.0;
};

//! Denominator (s^2/w^2 + 2 zeta s/w + 1)(T3 s + 1), or with s for (T3 s + 1) when
//! integrating, highest power first, in seconds.
std::array<double, 4> denominator(const Shape& p, double t0, bool integrating) {
  const double w = std::exp(p[1]) / t0, zeta = std::exp(p[2]), t3 = std::exp(p[3]) * t0;
  const double a2 = 1.0 / (w * w), a1 = 2.0 * zeta / w;
  if (integrating) return {a2, a1, 1.0, 0.0};
  return {a2 * t3, a2 + a1 * t3, a1 + t3, 1.0};
}

struct Fit {
  const std::vector<Record>* records = nullptr;
  double t0 = 1.0;
  bool integrating = false;
  int evaluations = 0;
  double c0 = 0.0, c1 = 0.0;       // the last evaluation's linear coefficients

  //! Simulates the two outputs of 1/D (z, z') over every record with this shape and calls
  //! f(z, z', y) for each sample in order.
  template <class F>
  void for_each_sample(const Shape& p, F&& f) const {
    const std::array<double, 4> d = denominator(p, t0, integrating);
    // 1/D in controllable canonical form: x = (z, z', z''), outputs z and z'.
    StateSpace ss;
    ss.a = Eigen::MatrixXd::Zero(3, 3);
    ss.a(0, 1) = 1.0, ss.a(1, 2) = 1.0;
    ss.a(2, 0) = -d[3] / d[0], ss.a(2, 1) = -d[2] / d[0], ss.a(2, 2) = -d[1] / d[0];
    ss.b = Eigen::MatrixXd::Zero(3, 1);
    ss.b(2, 0) = 1.0 / d[0];
    ss.c = Eigen::MatrixXd::Zero(2, 3);
    ss.c(0, 0) = 1.0, ss.c(1, 1) = 1.0;
    ss.d = Eigen::MatrixXd::Zero(2, 1);
    ss.delay = std::max(0.0, p[0]) * t0;
    double last_ts = -1.0;
    DiscreteStateSpace dss;
    for (const Record& r : *records) {
      if (r.ts != last_ts) dss = discretize_zoh(ss, r.ts), last_ts = r.ts;
      const Eigen::Matrix3d phi = dss.phi;
      const Eigen::Vector3d g0 = dss.gamma0.col(0), g1 = dss.gamma1.col(0);
      const auto input = [&](long k) { return k >= 0 ? r.v[static_cast<std::size_t>(k)] : 0.0; };
      Eigen::Vector3d x = Eigen::Vector3d::Zero();
      const long n = static_cast<long>(r.y.size());
      for (long k = 0; k < n; ++k) {
        f(x(0), x(1), r.y[static_cast<std::size_t>(k)]);
        x = phi * x + g0 * input(k - dss.delay_samples) + g1 * input(k - dss.delay_samples - 1);
      }
    }
  }

  //! Sum of squared output errors of the best (c0, c1) for this shape; +inf when not finite.
  double sse(const Shape& p) {
    ++evaluations;
    double s00 = 0, s01 = 0, s11 = 0, s0y = 0, s1y = 0, syy = 0;
    for_each_sample(p, [&](double y0, double y1, double y) {
      s00 += y0 * y0, s01 += y0 * y1, s11 += y1 * y1;
      s0y += y0 * y, s1y += y1 * y, syy += y * y;
    });
    const double det = s00 * s11 - s01 * s01;
    if (det > 1e-12 * s00 * s11 && det > 0.0) {
      c0 = (s11 * s0y - s01 * s1y) / det;
      c1 = (s00 * s1y - s01 * s0y) / det;
    } else {
      c0 = s00 > 0.0 ? s0y / s00 : 0.0;  // s/D adds nothing the data can tell
      c1 = 0.0;
    }
    const double e = syy - 2.0 * (c0 * s0y + c1 * s1y) + c0 * c0 * s00 + 2.0 * c0 * c1 * s01 +
                     c1 * c1 * s11;
    return std::isfinite(e) ? std::max(0.0, e) : kInf;
  }

  //! The output errors y - (c0 z + c1 z') of every sample, in order.
  std::vector<double> residuals(const Shape& p, double b0, double b1) const {
    std::vector<double> out;
    for_each_sample(p, [&](double y0, double y1, double y) { out.push_back(y - b0 * y0 - b1 * y1); });
    return out;
  }
};

double nlopt_sse(unsigned, const double* x, double*, void* data) {
  Shape p;
  std::copy(x, x + kShape, p.begin());
  const double e = static_cast<Fit*>(data)->sse(p);
  return std::isfinite(e) ? e : std::numeric_limits<double>::max();
}

//! The usable responses as records; the largest |r| of them in max_amplitude.
std::vector<Record> records_of(std::span<const StepResponse* const> responses, bool held,
                               double& max_amplitude) {
  std::vector<Record> out;
  for (const StepResponse* r : responses) {
    if (r == nullptr || r->diverged || r->y.size() < 20 || r->u.size() != r->y.size() ||
        r->t.size() != r->y.size())
      continue;
    const double ts = r->t[1] - r->t[0];
    const double span = r->t.back() - r->t.front();
    const double steps = static_cast<double>(r->t.size() - 1);
    if (!(ts > 0.0) || std::abs(span - ts * steps) > 1e-6 * span) continue;
    // Not at rest when the step came (5 %: measurement noise on the first sample passes).
    if (std::abs(r->y.front()) > 0.05 * std::abs(r->amplitude)) continue;
    if (!std::all_of(r->y.begin(), r->y.end(), [](double v) { return std::isfinite(v); }) ||
        !std::all_of(r->u.begin(), r->u.end(), [](double v) { return std::isfinite(v); }))
      continue;
    Record rec;
    rec.ts = ts;
    rec.y = r->y;
    rec.v.resize(r->u.size());
    for (std::size_t k = 0; k < r->u.size(); ++k)
      rec.v[k] = held || k + 1 == r->u.size() ? r->u[k] : 0.5 * (r->u[k] + r->u[k + 1]);
    max_amplitude = std::max(max_amplitude, std::abs(r->amplitude));
    out.push_back(std::move(rec));
  }
  return out;
}

//! The lowest SSE of one structure and its shape: a log grid, then BOBYQA from its best points.
std::pair<double, Shape> fit_structure(Fit& fit, bool integrating, const IdentificationOptions& o,
                                       const Shape* warm_start = nullptr) {
  fit.integrating = integrating;
  Shape low = kLow, high = kHigh;
  if (integrating) low[3] = high[3] = 0.0;  // T3 has no part
  // The global stage: a log grid over the shape, or the warm start alone.
  const double delays[] = {0.0, 0.1, 0.3, 0.7, 1.5};
  const double omegas[] = {0.3, 1.0, 3.0, 10.0};
  const double zetas[] = {0.1, 0.3, 0.7, 1.5, 4.0};
  const double lags[] = {0.01, 0.1, 0.5, 2.0, 10.0};
  std::vector<std::pair<double, Shape>> grid;
  if (warm_start) {
    grid.emplace_back(fit.sse(*warm_start), *warm_start);
  } else {
    for (double l : delays)
      for (double w : omegas)
        for (double z : zetas)
          for (double t3 : lags) {
            const Shape p{l, std::log(w), std::log(z), integrating ? 0.0 : std::log(t3)};
            grid.emplace_back(fit.sse(p), p);
            if (integrating) break;
          }
  }
  std::sort(grid.begin(), grid.end(), [](const auto& a, const auto& b) { return a.first < b.first; });

  double best = kInf;
  Shape best_shape{};
  const int starts = std::min<int>(o.local_starts, static_cast<int>(grid.size()));
  for (int i = 0; i < starts; ++i) {
    if (!std::isfinite(grid[static_cast<std::size_t>(i)].first)) break;
    Shape x = grid[static_cast<std::size_t>(i)].second;
    nlopt_opt opt = nlopt_create(NLOPT_LN_BOBYQA, kShape);
    nlopt_set_lower_bounds(opt, low.data());
    nlopt_set_upper_bounds(opt, high.data());
    const Shape step{0.05, 0.3, 0.3, integrating ? 1.0 : 0.3};
    nlopt_set_initial_step(opt, step.data());
    nlopt_set_min_objective(opt, nlopt_sse, &fit);
    nlopt_set_xtol_abs1(opt, 1e-4);
    nlopt_set_maxeval(opt, o.local_evaluations);
    for (int k = 0; k < kShape; ++k)
      x[static_cast<std::size_t>(k)] = std::clamp(x[static_cast<std::size_t>(k)],
                                                  low[static_cast<std::size_t>(k)],
                                                  high[static_cast<std::size_t>(k)]);
    double value = kInf;
    const nlopt_result status = nlopt_optimize(opt, x.data(), &value);
    nlopt_destroy(opt);
    if (status > 0 || status == NLOPT_ROUNDOFF_LIMITED) {
      if (value < best) best = value, best_shape = x;
    }
    if (grid[static_cast<std::size_t>(i)].first < best) {
      best = grid[static_cast<std::size_t>(i)].first, best_shape = grid[static_cast<std::size_t>(i)].second;
    }
  }
  return {best, best_shape};
}

//! The longest record [s].
double window_of(const std::vector<Record>& records) {
  double window = 0.0;
  for (const Record& r : records) window = std::max(window, r.ts * static_cast<double>(r.y.size() - 1));
  return window;
}

//! The model of a shape and its numerator (c0 + c1 s).
TransferFunction model_of(const Shape& p, double c0, double c1, double t0, bool integrating,
                          double window) {
  const std::array<double, 4> d = denominator(p, t0, integrating);
  const double delay = std::max(0.0, p[0]) * t0;
  // The integrating form contains every second-order plant without an integrator: its zero
  // cancels the pole at the origin. A zero slower than 100 windows is such a cancellation
  // (its effect over the window is below 1 %): the model is then written without both.
  if (integrating && std::abs(c0) * 100.0 * window < std::abs(c1))
    return TransferFunction::from_coefficients({c1}, {d[0], d[1], d[2]}, delay);
  return TransferFunction::from_coefficients({c1, c0}, {d[0], d[1], d[2], d[3]}, delay);
}

}  // namespace

void IdentificationOptions::validate() const {
  auto require = [](bool ok, const char* what) {
    if (!ok) throw std::invalid_argument(std::string("identification: ") + what);
  };
  require(std::isfinite(time_scale) && time_scale > 0.0, "time_scale must be finite and > 0");
  require(local_starts >= 1, "local_starts must be >= 1");
  require(local_evaluations >= 1, "local_evaluations must be >= 1");
}

std::optional<IdentifiedModel> identify_model(std::span<const StepResponse* const> responses,
                                              const IdentificationOptions& o) {
  o.validate();
  double amplitude = 0.0;
  const std::vector<Record> records = records_of(responses, o.held_input, amplitude);
  if (records.empty() || !(amplitude > 0.0)) return std::nullopt;
  std::size_t samples = 0;
  for (const Record& r : records) samples += r.y.size();

  // Both structures; an integrating plant is only approached by a very slow pole, whose Ki
  // the model then gets wrong (it walked Ki down by decades on ah-integrating).
  Fit fit;
  fit.records = &records;
  fit.t0 = o.time_scale;
  const IdentifiedModel* warm = o.warm_start;
  const auto [lag_sse, lag_shape] =
      warm && warm->integrating ? std::pair(kInf, Shape{})
                                : fit_structure(fit, false, o, warm ? &warm->shape : nullptr);
  const auto [integrating_sse, integrating_shape] =
      warm && !warm->integrating ? std::pair(kInf, Shape{})
                                 : fit_structure(fit, true, o, warm ? &warm->shape : nullptr);
  fit.integrating = integrating_sse < lag_sse;
  double best = std::min(lag_sse, integrating_sse);
  Shape best_shape = fit.integrating ? integrating_shape : lag_shape;
  // A delay under a tenth of a sample cannot be told from none, and none keeps the model's
  // analog loop exact (and fast) to simulate.
  double min_ts = kInf;
  for (const Record& r : records) min_ts = std::min(min_ts, r.ts);
  if (best_shape[0] * o.time_scale < 0.1 * min_ts) {
    best_shape[0] = 0.0;
    best = fit.sse(best_shape);
  }
  if (!std::isfinite(best)) return std::nullopt;
  fit.sse(best_shape);  // its c0, c1
  if (!std::isfinite(fit.c0) || !std::isfinite(fit.c1) || (fit.c0 == 0.0 && fit.c1 == 0.0))
    return std::nullopt;
  IdentifiedModel out;
  out.model = model_of(best_shape, fit.c0, fit.c1, o.time_scale, fit.integrating, window_of(records));
  out.rms_error = std::sqrt(best / static_cast<double>(samples)) / amplitude;
  out.experiments = static_cast<int>(records.size());
  out.evaluations = fit.evaluations;
  out.integrating = fit.integrating;
  out.shape = best_shape;
  return out;
}

}  // namespace uslc

namespace uslc {
namespace {

//! The residuals' integrated autocorrelation time (1 + rho) / (1 - rho) of an AR(1) process
//! with their lag-1 correlation rho, each record on its own: how many samples count as one.
//! (The full sum of rho_k costs a pass per lag; the AR(1) form one pass.)
double autocorrelation_time(const std::vector<double>& e, const std::vector<Record>& records) {
  double var = 0.0, c = 0.0;
  std::size_t start = 0;
  for (const Record& r : records) {
    for (std::size_t k = start; k < start + r.y.size(); ++k) {
      var += e[k] * e[k];
      if (k > start) c += e[k] * e[k - 1];
    }
    start += r.y.size();
  }
  if (!(var > 0.0)) return 1.0;
  const double rho = std::clamp(c / var, 0.0, 1.0 - 1e-6);
  return std::min((1.0 + rho) / (1.0 - rho), static_cast<double>(e.size()));
}

}  // namespace

std::optional<ModelSet> model_set(std::span<const StepResponse* const> responses,
                                  const IdentifiedModel& fitted, const IdentificationOptions& o,
                                  double confidence) {
  o.validate();
  if (!(confidence > 0.0 && confidence < 1.0))
    throw std::invalid_argument("identification: confidence must be in (0, 1)");
  double amplitude = 0.0;
  const std::vector<Record> records = records_of(responses, o.held_input, amplitude);
  if (records.empty()) return std::nullopt;
  Fit fit;
  fit.records = &records;
  fit.t0 = o.time_scale;
  fit.integrating = fitted.integrating;
  const Shape p0 = fitted.shape;
  fit.sse(p0);
  const double c0 = fit.c0, c1 = fit.c1;
  const std::vector<double> e0 = fit.residuals(p0, c0, c1);
  // The parameters: the shape (T3 not when integrating), c0, c1.
  const int shape_params = fitted.integrating ? kShape - 1 : kShape;
  const int n_params = shape_params + 2;
  const auto n = static_cast<Eigen::Index>(e0.size());
  if (n <= n_params) return std::nullopt;
  Eigen::MatrixXd jac(n, n_params);
  constexpr double h = 1e-4;
  for (int i = 0; i < shape_params; ++i) {
    Shape hi = p0, lo = p0;
    hi[static_cast<std::size_t>(i)] += h;
    lo[static_cast<std::size_t>(i)] -= i == 0 && p0[0] < h ? 0.0 : h;  // no negative delay
    const std::vector<double> e_hi = fit.residuals(hi, c0, c1), e_lo = fit.residuals(lo, c0, c1);
    const double dx = hi[static_cast<std::size_t>(i)] - lo[static_cast<std::size_t>(i)];
    for (Eigen::Index k = 0; k < n; ++k)
      jac(k, i) = (e_hi[static_cast<std::size_t>(k)] - e_lo[static_cast<std::size_t>(k)]) / dx;
  }
  // d e / d c0 = -z, d e / d c1 = -z': the residuals at (c0 + 1, c1) and (c0, c1 + 1).
  const std::vector<double> e_c0 = fit.residuals(p0, c0 + 1.0, c1), e_c1 = fit.residuals(p0, c0, c1 + 1.0);
  for (Eigen::Index k = 0; k < n; ++k) {
    const auto kk = static_cast<std::size_t>(k);
    jac(k, shape_params) = e_c0[kk] - e0[kk];
    jac(k, shape_params + 1) = e_c1[kk] - e0[kk];
  }
  double sse = 0.0;
  for (double v : e0) sse += v * v;
  ModelSet set;
  set.autocorrelation_time = autocorrelation_time(e0, records);
  const double sigma2 = sse / static_cast<double>(n - n_params) * set.autocorrelation_time;
  set.radius = std::sqrt(boost::math::quantile(boost::math::chi_squared(n_params), confidence));
  const double window = window_of(records);
  set.models.push_back(model_of(p0, c0, c1, o.time_scale, fitted.integrating, window));
  const Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig(jac.transpose() * jac);
  const Eigen::VectorXd lambda = eig.eigenvalues();
  // Directions the data do not determine (relative eigenvalue below 1e-12) make the set
  // unbounded: it is then not determined, and holds the fit alone.
  set.determined = eig.info() == Eigen::Success && lambda.minCoeff() > 1e-12 * lambda.maxCoeff() &&
                   std::isfinite(sigma2);
  if (!set.determined) return set;
  // Each end is pulled in (halved, at most 4 times) until its own output error lies within
  // the likelihood-ratio region SSE <= SSE_fit (1 + radius^2 tau / (N - p)), the same boundary
  // where the model is linear in theta: far out the linearisation overstates what the data
  // allow (an undamped or unstable model that fits the data no better than chance).
  const double allowed = sse * (1.0 + set.radius * set.radius * set.autocorrelation_time /
                                          static_cast<double>(n - n_params));
  for (int i = 0; i < n_params; ++i) {
    const Eigen::VectorXd axis = eig.eigenvectors().col(i) * (set.radius * std::sqrt(sigma2 / lambda(i)));
    for (double sign : {1.0, -1.0}) {
      Shape p = p0;
      double b0 = c0, b1 = c1;
      bool inside = false;
      for (double t = sign, halvings = 0; halvings <= 4 && !inside; t *= 0.5, ++halvings) {
        for (int j = 0; j < shape_params; ++j) p[static_cast<std::size_t>(j)] = p0[static_cast<std::size_t>(j)] + t * axis(j);
        b0 = c0 + t * axis(shape_params), b1 = c1 + t * axis(shape_params + 1);
        double e = 0.0;
        try {
          for (double v : fit.residuals(p, b0, b1)) e += v * v;
        } catch (const std::invalid_argument&) {
          e = kInf;  // a shape too far out to simulate
        }
        inside = e <= allowed;
      }
      if (!inside) continue;  // not within the region even 1/16 of the way out: left out
      TransferFunction m = model_of(p, b0, b1, o.time_scale, fitted.integrating, window);
      const auto finite = [](const std::vector<double>& v) {
        return std::all_of(v.begin(), v.end(), [](double x) { return std::isfinite(x); });
      };
      if (finite(m.num) && finite(m.den) && std::isfinite(m.delay)) set.models.push_back(std::move(m));
    }
  }
  return set;
}

}  // namespace uslc
