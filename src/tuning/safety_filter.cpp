#include "uslc/tuning/safety_filter.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <stdexcept>

#include "uslc/analysis/loop_margins.hpp"
#include "uslc/analysis/loop_sensitivity.hpp"
#include "uslc/metrics/step_info.hpp"
#include "uslc/plant/plant.hpp"
#include "uslc/support/shown_input.hpp"
#include "uslc/tuning/model_proposal.hpp"
#include "uslc/tuning/tuner.hpp"

namespace uslc {
namespace {

constexpr int kMsPointsPerDecade = 100;  // as the model proposals' (a delayed loop's ripples)

//! The point a fraction of the way from a to b: in ln where both gains are positive, else
//! linear (a gain that one side has at 0).
PidGains between(const PidGains& a, const PidGains& b, double fraction) {
  const auto mix = [fraction](double x, double y) {
    return x > 0.0 && y > 0.0 ? x * std::pow(y / x, fraction) : x + (y - x) * fraction;
  };
  PidGains g = b;
  g.kp = mix(a.kp, b.kp), g.ki = mix(a.ki, b.ki), g.kd = mix(a.kd, b.kd);
  return g;
}

//! The largest |ln| ratio between two gain sets over the gains both have positive.
double log_distance(const PidGains& a, const PidGains& b) {
  double d = 0.0;
  for (auto [x, y] : {std::pair{a.kp, b.kp}, {a.ki, b.ki}, {a.kd, b.kd}})
    if (x > 0.0 && y > 0.0) d = std::max(d, std::abs(std::log(y / x)));
  return d;
}

FilterVerdict failed(std::string constraint, double predicted, double bound, int model) {
  return {false, std::move(constraint), predicted, bound, model};
}

}  // namespace

ResponseBounds response_bounds(const StepResponse& r, int persistence) {
  ResponseBounds b;
  b.diverged = r.diverged;
  if (b.diverged) return b;
  const double os = standard_step_info(r.t, r.y, r.t0).overshoot / 100.0;
  b.overshoot = std::isfinite(os) ? os : 0.0;
  // The largest value held over `persistence` samples: the least of each run of that length.
  const auto held = [&](const std::vector<double>& v, auto f) {
    const auto p = static_cast<std::size_t>(std::max(persistence, 1));
    double best = -std::numeric_limits<double>::infinity();
    for (std::size_t k = 0; k + p <= v.size(); ++k) {
      double least = std::numeric_limits<double>::infinity();
      for (std::size_t i = k; i < k + p; ++i) least = std::min(least, f(v[i]));
      best = std::max(best, least);
    }
    return best;
  };
  b.peak_abs_u = held(r.u, [](double u) { return std::abs(u); });
  b.y_max = held(r.y, [](double y) { return y; });
  b.y_min = -held(r.y, [](double y) { return -y; });
  return b;
}

void SafetyFilterSettings::validate() const {
  const auto require = [](bool ok, const char* what) {
    if (!ok) throw std::invalid_argument(std::string("safety filter: ") + what);
  };
  require(confidence > 0.0 && confidence < 1.0, "confidence must be in (0, 1)");
  require(std::isfinite(margin) && margin >= 0.0 && margin < 1.0, "margin must be in [0, 1)");
  require(fit_responses >= 1, "fit_responses must be >= 1");
  require(min_responses >= 1 && min_responses <= fit_responses,
          "min_responses must be in [1, fit_responses]");
  require(std::isfinite(max_fit_error) && max_fit_error > 0.0, "max_fit_error must be > 0");
  require(std::isfinite(trust_radius) && trust_radius > 0.0, "trust_radius must be > 0");
  require(std::isfinite(trust_growth) && trust_growth >= 0.0, "trust_growth must be >= 0");
  require(back_off_steps >= 0, "back_off_steps must be >= 0");
  require(refusals >= 1, "refusals must be >= 1");
}

std::string FilterVerdict::text() const {
  if (passed) return {};
  std::string t = constraint;
  if (std::isfinite(predicted)) {
    const bool percent = constraint == "overshoot";
    t += " " + shown_number(percent ? 100.0 * predicted : predicted, 4) + (percent ? "%" : "") +
         " > " + shown_number(percent ? 100.0 * bound : bound, 4) + (percent ? "%" : "");
  }
  return model >= 0 ? t + " on model " + std::to_string(model) : t;
}

SafetyFilter::SafetyFilter(const TunerSettings& settings, const PidSettings& controller,
                           const ExperimentSettings& case_experiment)
    : s_(settings.filter), max_sensitivity_(settings.max_sensitivity), controller_(controller) {
  // The model proposals' scale: the window's fifteenth, only the fit's grid depends on it.
  identification_.time_scale = (case_experiment.duration - case_experiment.t0) / 15.0;
  identification_.held_input = case_experiment.mode == ControllerMode::discrete;
}

void SafetyFilter::observe(const StepResponse& response, const PidGains& gains, bool safe,
                           const SafetyLimits& limits) {
  limits_ = limits;
  if (safe) safe_.push_back({gains, response_bounds(response, limits.persistence)});
  responses_.push_back(response);
  if (static_cast<int>(responses_.size()) > s_.fit_responses) responses_.pop_front();
  stale_ = true;
}

void SafetyFilter::reset() {
  responses_.clear();
  safe_.clear();
  reference_.reset();
  error_.clear();
  fit_.reset();
  set_.reset();
  stale_ = false;
}

void SafetyFilter::refit() {
  stale_ = false;
  std::vector<const StepResponse*> data;
  for (const StepResponse& r : responses_) data.push_back(&r);
  // From the last fit (its shape moves little with one more response); from scratch when
  // that is poor.
  IdentificationOptions o = identification_;
  if (fit_) {
    o.warm_start = &*fit_;
    o.local_evaluations = 300;
    std::optional<IdentifiedModel> warm = identify_model(data, o);
    fit_ = warm && warm->rms_error <= s_.max_fit_error ? std::move(warm) : identify_model(data, identification_);
  } else {
    fit_ = identify_model(data, identification_);
  }
  set_ = fit_ ? model_set(data, *fit_, identification_, s_.confidence) : std::nullopt;
}

double SafetyFilter::trust_radius() const {
  const double safe = static_cast<double>(std::max<std::size_t>(safe_.size(), 1) - 1);
  return s_.trust_radius * (1.0 + s_.trust_growth * safe);
}

FilterVerdict SafetyFilter::check_trust(const PidGains& gains) const {
  double nearest = std::numeric_limits<double>::infinity();
  for (const Seen& x : safe_) nearest = std::min(nearest, log_distance(x.gains, gains));
  const double radius = trust_radius();
  if (nearest <= radius * (1.0 + 1e-9)) return {};
  return failed("trust radius", nearest, radius, -1);
}

double SafetyFilter::ms_of(const TransferFunction& model, const PidGains& gains) const {
  return max_sensitivity(model, gains, identification_.time_scale, kMsPointsPerDecade);
}

std::optional<ResponseBounds> SafetyFilter::predict(const TransferFunction& model,
                                                    const PidGains& gains,
                                                    const ExperimentSettings& experiment) {
  ++predictions_;
  controller_.gains = gains;
  try {
    run_step_experiment(Plant(model), controller_, model_experiment(experiment, model), buffer_);
    ResponseBounds b = response_bounds(buffer_, limits_.persistence);
    // A loop the window shows diverging slowly, or not at all, is unstable all the same.
    b.unstable = !closed_loop_stable(model, gains);
    return b;
  } catch (const std::invalid_argument&) {
    return std::nullopt;  // a model the simulator refuses (poles decades apart): no judge
  }
}

void SafetyFilter::set_reference(const PidGains& safe, const ExperimentSettings& experiment) {
  reference_ = safe;
  error_.clear();
  reference_ms_.clear();
  reference_unstable_.clear();
  const auto seen = std::find_if(safe_.begin(), safe_.end(), [&](const Seen& x) { return !gains_differ(x.gains, safe, 1e-12); });
  for (const TransferFunction& m : set_->models) {
    reference_ms_.push_back(max_sensitivity_ > 0.0 ? ms_of(m, safe) : 0.0);
    const std::optional<ResponseBounds> predicted = predict(m, safe, experiment);
    reference_unstable_.push_back(predicted && predicted->unstable);
    if (!predicted || predicted->diverged) {
      error_.emplace_back(std::nullopt);  // refuted, or no judge
      continue;
    }
    if (seen == safe_.end()) {
      error_.emplace_back(ResponseBounds{});
      continue;
    }
    const ResponseBounds& p = *predicted;
    const ResponseBounds& r = seen->measured;
    error_.push_back(ResponseBounds{false, false, r.overshoot - p.overshoot, r.peak_abs_u - p.peak_abs_u,
                                    r.y_max - p.y_max, r.y_min - p.y_min});
  }
}

FilterVerdict SafetyFilter::judge(const ResponseBounds& p, const ResponseBounds& error, int index,
                                  const TransferFunction& model, const PidGains& gains) const {
  if (p.diverged) return failed("diverged", NAN, NAN, index);
  // Stable on the fit always (a loop the plant runs within the bounds may still be unstable,
  // the fit's poles say so: then the candidates must lead out); on another model of the set
  // unless it calls the safe gains unstable too (its poles are refuted there).
  if (p.unstable && (index == 0 || !reference_unstable_[static_cast<std::size_t>(index)]))
    return failed("unstable", NAN, NAN, index);
  const double keep = 1.0 - s_.margin, step = std::abs(buffer_.amplitude);
  if (const double u = p.peak_abs_u + error.peak_abs_u; u > keep * limits_.max_abs_u)
    return failed("|u|", u, keep * limits_.max_abs_u, index);
  if (const double y = p.y_max + error.y_max; y > limits_.y_max - s_.margin * step)
    return failed("y", y, limits_.y_max - s_.margin * step, index);
  if (const double y = p.y_min + error.y_min; y < limits_.y_min + s_.margin * step)
    return failed("y", y, limits_.y_min + s_.margin * step, index);
  if (const double os = p.overshoot + error.overshoot; os > keep * limits_.max_overshoot)
    return failed("overshoot", os, keep * limits_.max_overshoot, index);
  // No less robust than the limit, or than the safe gains where they are not (a candidate
  // may always make a fragile loop more robust).
  if (max_sensitivity_ > 0.0) {
    const double limit = std::max(max_sensitivity_, reference_ms_[static_cast<std::size_t>(index)]);
    if (const double ms = ms_of(model, gains); !(ms <= limit)) return failed("Ms", ms, limit, index);
  }
  return {};
}

FilterVerdict SafetyFilter::check(const PidGains& safe, const PidGains& gains,
                                  const ExperimentSettings& experiment) {
  if (stale_) refit(), reference_.reset();
  if (set_ && !(reference_ && !gains_differ(*reference_, safe, 1e-12))) set_reference(safe, experiment);
  // Untrusted: no fit, a poor one, an undetermined set, or a fit refuted at the safe gains.
  if (!trusted() || !error_.front()) {
    const FilterVerdict near = check_trust(gains);
    // A poor model still tells gross faults, and |u| at the step (y is 0 there on every model).
    if (!near.passed || !set_ || !error_.front()) return near;
    const std::optional<ResponseBounds> p = predict(set_->models.front(), gains, experiment);
    return p ? judge(*p, *error_.front(), 0, set_->models.front(), gains) : near;
  }
  for (std::size_t i = 0; i < set_->models.size(); ++i) {
    if (!error_[i]) continue;  // refuted at the safe gains
    const TransferFunction& m = set_->models[i];
    const std::optional<ResponseBounds> p = predict(m, gains, experiment);
    if (!p) continue;
    if (FilterVerdict v = judge(*p, *error_[i], static_cast<int>(i), m, gains); !v.passed) return v;
  }
  return {};
}

bool SafetyFilter::unstable_on_fit(const PidGains& gains) {
  if (stale_) refit(), reference_.reset();
  return fit_ && !closed_loop_stable(fit_->model, gains);
}

bool SafetyFilter::refuted_at(const PidGains& gains, const StepResponse& observed,
                              const ExperimentSettings& experiment) {
  if (stale_) refit(), reference_.reset();
  if (!fit_ || observed.diverged || observed.y.empty()) return false;
  ExperimentSettings window = experiment;
  window.duration = observed.duration;
  controller_.gains = gains;
  try {
    run_step_experiment(Plant(fit_->model), controller_, model_experiment(window, fit_->model),
                        buffer_);
  } catch (const std::invalid_argument&) {
    return false;  // a model the simulator refuses says nothing
  }
  const auto [lo, hi] = std::minmax_element(observed.y.begin(), observed.y.end());
  const double step = std::abs(observed.amplitude);
  if (buffer_.diverged) return true;
  return std::any_of(buffer_.y.begin(), buffer_.y.end(), [&](double y) {
    return !std::isfinite(y) || y < *lo - step || y > *hi + step;
  });
}

SafetyFilter::Outcome SafetyFilter::filter(const PidGains& safe, const PidGains& candidate,
                                           const ExperimentSettings& experiment) {
  Outcome out;
  out.verdict = check(safe, candidate, experiment);
  if (out.verdict.passed) {
    out.gains = candidate;
    return out;
  }
  for (int i = 1; i <= s_.back_off_steps; ++i) {
    const double fraction = std::ldexp(1.0, -i);
    const PidGains g = between(safe, candidate, fraction);
    if (check(safe, g, experiment).passed) {
      out.gains = g;
      out.fraction = fraction;
      out.adjustment = "1/" + std::to_string(1 << i) + " of the way";
      return out;
    }
  }
  // The nearest variants first: one gain kept at its safe value, then two.
  out.fraction = 0.0;
  static constexpr std::array<unsigned, 6> kKept = {1, 2, 4, 3, 5, 6};  // bits: Kp, Ki, Kd
  for (unsigned kept : kKept) {
    PidGains g = candidate;
    std::string names;
    const auto keep = [&](unsigned bit, double& gain, double value, const char* name) {
      if (!(kept & bit)) return;
      gain = value;
      names += names.empty() ? name : std::string(", ") + name;
    };
    keep(1, g.kp, safe.kp, "Kp"), keep(2, g.ki, safe.ki, "Ki"), keep(4, g.kd, safe.kd, "Kd");
    if (!gains_differ(g, safe, 1e-12) || !check(safe, g, experiment).passed) continue;
    out.gains = g;
    out.adjustment = names + " kept";
    return out;
  }
  return out;
}

}  // namespace uslc
