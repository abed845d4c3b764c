#include "uslc/analysis/relay_probe.hpp"

#include <algorithm>
#include <cmath>
#include <numbers>
#include <optional>
#include <span>
#include <stdexcept>
#include <string>
#include <vector>

#include "uslc/metrics/noise.hpp"
#include "uslc/support/shown_input.hpp"

namespace uslc {
namespace {

constexpr double kDegree = std::numbers::pi / 180.0;
constexpr int kPeriods = 4;            // whole periods read, at least
constexpr int kSamplesPerPeriod = 16;  // at least
constexpr double kPeriodsPerWindow = 24.0;
constexpr double kNoiseBand = 3.0;  // the hysteresis, at least, in noise stds

//! The whole periods of the window's second half: between its first and last upward switch.
struct Cycle {
  std::size_t first = 0, last = 0;
  int periods = 0;
  double period = 0.0;     //!< [s]
  double amplitude = 0.0;  //!< half the output's peak-to-peak
};

std::optional<Cycle> read_cycle(const StepResponse& r) {
  const std::size_t n = r.u.size();
  std::vector<std::size_t> ups;
  for (std::size_t k = std::max<std::size_t>(n / 2, 1); k < n; ++k)
    if (r.u[k] > r.u[k - 1]) ups.push_back(k);
  if (ups.size() < kPeriods + 1) return std::nullopt;
  Cycle c;
  c.first = ups.front();
  c.last = ups.back();
  c.periods = static_cast<int>(ups.size()) - 1;
  c.period = (r.t[c.last] - r.t[c.first]) / c.periods;
  const auto [lo, hi] = std::minmax_element(r.y.begin() + static_cast<std::ptrdiff_t>(c.first),
                                            r.y.begin() + static_cast<std::ptrdiff_t>(c.last));
  c.amplitude = 0.5 * (*hi - *lo);
  return c;
}

//! G(jw) from the first harmonics of the samples of y and of the held u over the cycle's
//! periods: their ratio is the sampled plant's, which is the continuous one's times the hold's.
std::complex<double> plant_point(const StepResponse& r, const Cycle& c, double w, double ts) {
  std::complex<double> y{}, u{};
  for (std::size_t k = c.first; k < c.last; ++k) {
    const std::complex<double> turn = std::polar(1.0, -w * r.t[k]);
    y += r.y[k] * turn;
    u += r.u[k] * turn;
  }
  const std::complex<double> hold =
      (1.0 - std::polar(1.0, -w * ts)) / std::complex<double>(0.0, w * ts);
  return y / u / hold;
}

ExperimentSettings test_settings(const RelayProbeOptions& o, double hysteresis, double window) {
  ExperimentSettings s;
  s.amplitude = 0.0;
  s.relay_amplitude = o.amplitude;
  s.relay_hysteresis = hysteresis;
  s.duration = window;
  s.sample_time = window / o.samples;
  return s;
}

//! The search for h. From h = 0 (or half the chatter's amplitude) up, which moves the
//! oscillation down the plant's frequency response: by the factor the last two tests' phases
//! extrapolate to the target (at least 4, at most 16), until the phase crosses the target or a
//! test cannot be held; then the geometric mean of the bracket. The phase need not be monotonic
//! in h (it falls from -90 deg with h on 1/(s-1), rises from -180 deg on G2B), only continuous;
//! where its error grows again before any crossing, the plant's phase peaks short of the target
//! and the search ends (the probe then takes the test nearest it).
class HysteresisSearch {
 public:
  //! A resolved test at h with phase error `error` (deg); returns the next h.
  double resolved(double h, double error, double amplitude) {
    if (first_sign_ == 0) first_sign_ = error < 0.0 ? -1 : 1;
    if ((error < 0.0 ? -1 : 1) != first_sign_) {
      far_ = h;
      crossed_ = true;
      return next(h);
    }
    if (!crossed_ && h > last_h_ && last_h_ > 0.0 && std::abs(error) >= std::abs(last_error_))
      peaked_ = true;
    double factor = 4.0;
    if (h > 0.0 && last_h_ > 0.0 && error != last_error_) {
      const double steps = -error / (error - last_error_) * std::log(h / last_h_);
      if (std::isfinite(steps)) factor = std::clamp(std::exp(steps), 4.0, 16.0);
    }
    if (h > 0.0) last_h_ = h, last_error_ = error;
    near_ = h;
    return next(h > 0.0 ? h * factor / 4.0 : 0.5 * amplitude / 4.0);
  }
  //! A test at h that was not resolved (its period under 16 samples): a larger h.
  double unresolved(double h, double amplitude) {
    near_ = h;
    return next(h > 0.0 ? h : 0.5 * amplitude / 4.0);
  }
  //! A test at h that could not be held (diverged or at a bound): h is past the far end.
  double lost(double h) {
    ++lost_;
    far_ = h;
    return next(h);
  }
  bool bracketed() const { return far_ > 0.0; }
  //! Nothing more to learn: the bracket closed, the phase peaked, or three tests were lost (on
  //! 1/(s-1) the target lies at h = 0.55 d, the relay loses the plant beyond 0.64 d).
  bool done() const { return peaked_ || lost_ >= 3 || (bracketed() && far_ <= 1.05 * near_); }

 private:
  //! From below the bracket 4 h; within it, its geometric mean.
  double next(double h) const {
    if (bracketed()) return near_ > 0.0 ? std::sqrt(near_ * far_) : far_ / 4.0;
    return 4.0 * h;
  }
  int first_sign_ = 0, lost_ = 0;
  bool peaked_ = false, crossed_ = false;
  double near_ = 0.0;  //!< the largest h on the side of the first resolved test
  double far_ = 0.0;   //!< the smallest h past the target (0: none yet)
  double last_h_ = 0.0, last_error_ = 0.0;  //!< the last resolved test with h > 0
};

RelayProbe with_tests(RelayProbe p, int tests) {
  p.experiments = tests;
  return p;
}

[[noreturn]] void cannot_hold(const StepResponse& r, double d, bool aborted) {
  const double t = r.t.empty() ? 0.0 : r.t.back();
  throw std::runtime_error(
      std::string("the relay test (a relay of amplitude ") + shown_number(d) +
      (aborted ? ") crossed an output bound after " : ") diverged after ") + shown_number(t) +
      " s: it cannot hold the plant about its operating point (a plant of negative sign needs "
      "its input or output negated, one that needs phase lead to be held a case file with "
      "stabilising gains; else a larger --amplitude)");
}

}  // namespace

void RelayProbeOptions::validate() const {
  if (!std::isfinite(amplitude) || !(amplitude > 0.0))
    throw std::invalid_argument("relay probe: the relay amplitude must be finite and > 0");
  if (!std::isfinite(first_window) || !(first_window > 0.0))
    throw std::invalid_argument("relay probe: the first window must be finite and > 0");
  if (samples < 500) throw std::invalid_argument("relay probe: samples must be >= 500");
  if (max_experiments < 1) throw std::invalid_argument("relay probe: at least 1 experiment");
  if (!(target_phase_deg > -180.0 && target_phase_deg < -90.0) || !(phase_tolerance_deg > 0.0))
    throw std::invalid_argument(
        "relay probe: the target phase must be in (-180, -90) deg and "
        "its tolerance > 0");
}

RelayProbe probe_relay(const RelayRunner& run, const RelayProbeOptions& o) {
  o.validate();
  double window = o.first_window, h = 0.0, held = 0.0;  // held: the largest amplitude held
  HysteresisSearch search;
  std::optional<RelayProbe> best;  // the resolved test nearest the target phase
  std::string last = "no test oscillated";
  int k = 1;
  for (; k <= o.max_experiments && !search.done(); ++k) {
    ExperimentSettings s = test_settings(o, h, window);
    // A test that drifts 100 times beyond the largest oscillation held so far is lost.
    if (held > 0.0) s.divergence_limit = 100.0 * held;
    const StepResponse r = run(s);
    if (r.aborted || r.diverged) {
      if (h == 0.0 || (!search.bracketed() && held == 0.0)) cannot_hold(r, o.amplitude, r.aborted);
      last = "the test at hysteresis " + shown_number(h) + " was lost";
      const double next = search.lost(h);
      window *= std::sqrt(next / h);
      h = next;
      continue;
    }
    const std::optional<Cycle> c = read_cycle(r);
    if (!c) {  // too few switches: a longer window
      window *= 4.0;
      last = "the last test, over " + shown_number(s.duration) + " s, switched too seldom";
      continue;
    }
    const double w = 2.0 * std::numbers::pi / c->period;
    const std::complex<double> g = plant_point(r, *c, w, s.sample_time);
    const double error = std::arg(g) / kDegree - o.target_phase_deg;
    double next = 0.0;
    // Below kNoiseBand noise stds, noise and not the plant decides when the relay switches.
    const double noise_floor = kNoiseBand * estimate_noise_std(std::span(r.y).subspan(c->first));
    if (c->period >= kSamplesPerPeriod * s.sample_time && h >= noise_floor) {
      held = std::max(held, c->amplitude);
      RelayProbe p{w, g, o.amplitude, h, c->amplitude, k, r};
      if (!best || std::abs(error) < std::abs(std::arg(best->point) / kDegree - o.target_phase_deg))
        best = std::move(p);
      if (std::abs(error) <= o.phase_tolerance_deg) return with_tests(std::move(*best), k);
      next = search.resolved(h, error, c->amplitude);
    } else {
      next = std::max(search.unresolved(h, c->amplitude), (4.0 / 3.0) * noise_floor);
    }
    last = "the last test's phase was " + shown_number(error + o.target_phase_deg) + " deg at " +
           shown_number(w) + " rad/s";
    // The period grows about as sqrt(h): the next window holds ~24 of the next h's periods.
    window = kPeriodsPerWindow * c->period * (h > 0.0 ? std::sqrt(next / h) : 4.0);
    h = next;
  }
  // Twice the tolerance at most: further off, one point makes a poor start (on 1/((s-1)(s+2)),
  // whose phase peaks at -160 deg, the start from -162 deg had Ms 10).
  if (best &&
      std::abs(std::arg(best->point) / kDegree - o.target_phase_deg) <= 2.0 * o.phase_tolerance_deg)
    return with_tests(std::move(*best), k - 1);
  throw std::runtime_error("the relay test found no steady oscillation with a phase within " +
                           shown_number(o.phase_tolerance_deg) + " deg of " +
                           shown_number(o.target_phase_deg) + " deg, nor within twice that, in " +
                           std::to_string(k - 1) + " tests (" + last + ")");
}

}  // namespace uslc
