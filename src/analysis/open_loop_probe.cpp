#include "uslc/analysis/open_loop_probe.hpp"

#include "uslc/support/shown_input.hpp"

#include <algorithm>
#include <cmath>
#include <optional>
#include <stdexcept>
#include <string>

namespace uslc {
namespace {

enum class Shape { settled, ramp, too_short, accelerating, still };

//! The least-squares slope of y over samples [from, to).
double slope(const StepResponse& r, std::size_t from, std::size_t to) {
  const double n = static_cast<double>(to - from);
  double st = 0.0, sy = 0.0, stt = 0.0, sty = 0.0;
  for (std::size_t i = from; i < to; ++i) {
    st += r.t[i], sy += r.y[i], stt += r.t[i] * r.t[i], sty += r.t[i] * r.y[i];
  }
  return (n * sty - st * sy) / (n * stt - st * st);
}

//! The slope over the last 15 % of the samples is over `factor` x that over the 15 % before, in
//! the same direction (whatever `diverged` says: an integrator stopped at a bound is marked so).
bool grows_ever_faster(const StepResponse& r, double factor = 1.5) {
  const std::size_t n = r.y.size();
  if (n < 20) return false;
  const std::size_t tail = n - (3 * n) / 10, middle = (tail + n) / 2;
  const double s1 = slope(r, tail, middle), s2 = slope(r, middle, n);
  return s1 * s2 > 0.0 && std::abs(s2) > factor * std::abs(s1);
}

Shape classify(const StepResponse& r) {
  const std::size_t n = r.y.size();
  if (r.diverged) return Shape::accelerating;
  double largest = 0.0;
  for (double y : r.y) largest = std::max(largest, std::abs(y));
  if (largest == 0.0 || n < 20) return Shape::still;
  const std::size_t tail = n - (3 * n) / 10, middle = (tail + n) / 2;
  const double end = r.y.back();
  double spread = 0.0;
  for (std::size_t i = tail; i < n; ++i) spread = std::max(spread, std::abs(r.y[i] - end));
  if (end != 0.0 && spread <= 0.02 * std::abs(end)) return Shape::settled;
  const double s1 = slope(r, tail, middle), s2 = slope(r, middle, n);
  if (s1 * s2 > 0.0 && std::abs(s2 - s1) <= 0.02 * std::abs(s2)) return Shape::ramp;
  if (grows_ever_faster(r)) return Shape::accelerating;
  return Shape::too_short;
}

//! T = integral of (1 - y/y_end) over the window (trapezoids): the average residence time.
double residence_time(const StepResponse& r) {
  const double end = r.y.back();
  double area = 0.0;
  for (std::size_t i = 1; i < r.y.size(); ++i)
    area += (r.t[i] - r.t[i - 1]) * (1.0 - 0.5 * (r.y[i] + r.y[i - 1]) / end);
  return area;
}

OpenLoopProbe read_probe(const StepResponse& r, Shape shape, double amplitude) {
  OpenLoopProbe p;
  p.window = r.duration;
  p.response = r;
  if (shape == Shape::settled) {
    p.gain = r.y.back() / amplitude;
    p.time_scale = residence_time(r);
    return p;
  }
  const std::size_t n = r.y.size(), tail = n - (3 * n) / 10;
  const double s = slope(r, tail, n);
  p.integrating = true;
  p.gain = s / amplitude;
  const double lag = r.t[n - 1] - r.y[n - 1] / s;  // the asymptote y = s (t - lag)
  p.time_scale = std::max(lag, 0.0) + 1.0 / std::abs(p.gain);
  return p;
}

ExperimentSettings window_settings(const OpenLoopProbeOptions& o, double window) {
  ExperimentSettings s;
  s.open_loop = true;
  s.amplitude = o.amplitude;
  s.duration = window;
  s.sample_time = window / o.samples;
  return s;
}

OpenLoopUnstable unstable_plant(int experiments, double window, StepResponse last) {
  const std::string how = last.aborted ? "grew ever faster into an output bound after " +
                                             shown_number(last.t.empty() ? 0.0 : last.t.back()) + " s"
                          : last.diverged ? "diverged"
                                          : "grows ever faster";
  return OpenLoopUnstable("the plant's open-loop step " + how + " (" + std::to_string(experiments) +
                              " open-loop steps up to a window of " + shown_number(window) +
                              " s): an open-loop unstable plant needs a closed-loop start (a relay "
                              "test, or a case file with stabilising initial gains)",
                          experiments, std::move(last));
}

}  // namespace

void OpenLoopProbeOptions::validate() const {
  if (!std::isfinite(amplitude) || amplitude == 0.0)
    throw std::invalid_argument("open-loop probe: the amplitude must be finite and nonzero");
  if (!(first_window > 0.0) || !std::isfinite(first_window))
    throw std::invalid_argument("open-loop probe: the first window must be > 0 and finite");
  if (samples < 100) throw std::invalid_argument("open-loop probe: samples must be >= 100");
  if (max_experiments < 1) throw std::invalid_argument("open-loop probe: at least 1 experiment");
}

OpenLoopProbe probe_open_loop(const OpenLoopRunner& run, const OpenLoopProbeOptions& o) {
  o.validate();
  double window = o.first_window;
  Shape last = Shape::still;
  std::optional<OpenLoopProbe> ramp;  // a ramp seen on the last window, not yet confirmed
  StepResponse r;
  for (int k = 1; k <= o.max_experiments; ++k, window *= 4.0) {
    r = run(window_settings(o, window));
    // Into a bound with its slope still growing beyond a ramp's 2 % (G2B's slow pole: 9 % over
    // the last 15 % of 27.6 s): taken for unstable, and a relay test, which holds a plant about
    // 0 by feedback, is its way in; else the step was too large for the bounds.
    if (r.aborted && grows_ever_faster(r, 1.05)) throw unstable_plant(k, window, std::move(r));
    if (r.aborted)
      throw std::runtime_error("the open-loop step crossed an output bound after " +
                               shown_number(r.t.empty() ? 0.0 : r.t.back()) +
                               " s, before it settled: lower the amplitude or widen the bounds");
    last = classify(r);
    if (r.diverged) throw unstable_plant(k, window, std::move(r));  // longer ones diverge too
    if (last == Shape::ramp) {
      // A slow unstable pole looks like a ramp over a short tail (G2B's, at +0.022 rad/s, on
      // 1 s and 4 s); an integrator's ramp keeps its slope on the window the tuning runs,
      // 15 T, and on the window before it.
      OpenLoopProbe p = read_probe(r, last, o.amplitude);
      p.experiments = k;
      if (ramp && std::abs(p.gain - ramp->gain) <= 0.05 * std::abs(ramp->gain) &&
          window >= 15.0 * p.time_scale)
        return p;
      ramp = p;
      continue;
    }
    ramp.reset();
    if (last != Shape::settled) continue;
    OpenLoopProbe p = read_probe(r, last, o.amplitude);
    p.experiments = k;
    // Fewer than ~10 samples per T: once more on a window that resolves it.
    if (last == Shape::settled && 15.0 * p.time_scale < window / 10.0 && k < o.max_experiments) {
      const StepResponse fine = run(window_settings(o, 15.0 * p.time_scale));
      if (classify(fine) == Shape::settled) {
        const int experiments = k + 1;
        p = read_probe(fine, Shape::settled, o.amplitude);
        p.experiments = experiments;
      }
    }
    return p;
  }
  const std::string tried = " after " + std::to_string(o.max_experiments) +
                            " open-loop steps up to a window of " +
                            shown_number(window / 4.0) + " s";
  if (last == Shape::accelerating) throw unstable_plant(o.max_experiments, window / 4.0, std::move(r));
  if (last == Shape::still) throw std::runtime_error("the plant's output never moved" + tried);
  if (last == Shape::ramp)
    throw std::runtime_error("the plant's open-loop step ramped on the last window only" + tried +
                             ": its slope was never confirmed on a longer one");
  throw std::runtime_error("the plant's open-loop step neither settled nor ramped" + tried);
}

}  // namespace uslc
