// The final experiment on the learned gains (verify_result, TunerSettings::verification): a
// window long enough to settle, the safety limits checked, the verified indicators reported.

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <string>
#include <vector>

#include "uslc/analysis/identification.hpp"
#include "uslc/support/shown_input.hpp"
#include "uslc/tuning/evaluator.hpp"
#include "uslc/tuning/tuner.hpp"

namespace uslc {
namespace {

std::string g4(double v) { return shown_number(v, 4); }

//! The gains to verify, best first: the best, then the history's other safe robust
//! experiments by cost, each gains once; costs of the final learning window only (costs on
//! different windows are not compared).
std::vector<PidGains> candidates(const TuningResult& r, int count) {
  std::vector<const CycleRecord*> safe;
  for (const CycleRecord& c : r.history)
    if (!c.unsafe && !c.diverged && !c.too_sensitive && !c.over_overshoot_limit && c.phase != Phase::monitor &&
        c.window == r.window)
      safe.push_back(&c);
  std::stable_sort(safe.begin(), safe.end(),
                   [](const CycleRecord* a, const CycleRecord* b) { return a->cost < b->cost; });
  std::vector<PidGains> out{r.best_gains};
  for (const CycleRecord* c : safe) {
    if (static_cast<int>(out.size()) >= count) break;
    const bool seen = std::any_of(out.begin(), out.end(), [&](const PidGains& g) {
      return g.kp == c->gains.kp && g.ki == c->gains.ki && g.kd == c->gains.kd;
    });
    if (!seen) out.push_back(c->gains);
  }
  return out;
}

//! One candidate on windows that grow from the learning window until the band holds (or the
//! cap): verified or why not; `last` is its last response.
Verification verify_gains(Environment& env, const Evaluator& evaluator, const TunerSettings& s,
                          const SafetyLimits& limits, const PidGains& gains, double learned_on,
                          StepResponse& last) {
  const ExperimentSettings& es = env.settings();
  const double cap = (es.duration - es.t0) * s.verification.max_window;
  const double first = std::min(cap, std::max(es.duration - es.t0, learned_on));
  Verification v;
  v.ran = true;
  v.gains = gains;
  for (double window = first;; window = std::min(cap, window * s.verification.growth)) {
    last = env.run_window(gains, es.t0 + window);
    const StepResponse& r = last;
    ++v.experiments;
    Trial t = evaluator.evaluate(r, gains);
    Evaluator::judge_safety(t, r, limits);
    v.window = r.duration - r.t0;
    v.evaluation = t.evaluation;
    v.peak_abs_u = peak_abs_u(r);
    v.target_met = target_met(t.evaluation, s, r.amplitude);
    if (t.unsafe) {
      v.reason = t.unsafe_reason;
      return v;
    }
    if (settled_in_window(t.evaluation, v.window)) {
      v.verified = true;
      return v;
    }
    // A window that did not grow (an environment of fixed window) cannot show more.
    if (window >= cap || v.window < window * (1.0 - 1e-9)) {
      v.reason = "not settled within " + g4(v.window) + " s (2 % band)";
      return v;
    }
  }
}

//! The margins of the verified gains on a model identified from their response: what an
//! engineer reads off the Bode plot of a model fitted to the loop as it ran. The fit's grid is
//! scaled as the model proposals scale it (the case's window / 15).
void add_identified_margins(Verification& v, const StepResponse& response,
                            const ExperimentSettings& es) {
  IdentificationOptions io;
  io.time_scale = (es.duration - es.t0) / 15.0;
  io.held_input = es.mode == ControllerMode::discrete;
  const StepResponse* responses[] = {&response};
  const std::optional<IdentifiedModel> fit = identify_model(responses, io);
  if (!fit) {
    v.margins_why_none = response.diverged ? "the verified response diverged"
                                           : "no model fits the verified response";
    return;
  }
  v.identified_model = fit->model.to_string();
  try {
    v.margins = loop_margins(fit->model, v.gains);
  } catch (const std::invalid_argument& e) {
    v.margins_why_none = e.what();
  }
}

//! Methods other than tune() neither resolve the limits nor judge their experiments: here,
//! from their first experiment, each record after the fact.
void judge_records(TuningResult& result, const Evaluator& evaluator, const Environment& env,
                   const TunerSettings& s) {
  const StepResponse& first = result.responses.front();
  result.safety =
      resolve_safety(s.safety, first, evaluator.evaluate(first, result.initial_gains).evaluation,
                     env.controller(), env.settings());
  for (std::size_t i = 0; i < result.history.size() && i < result.responses.size(); ++i) {
    CycleRecord& c = result.history[i];
    c.unsafe_reason = safety_violation(result.responses[i], c.evaluation, result.safety);
    c.unsafe = !c.unsafe_reason.empty();
    result.unsafe_experiments += c.unsafe ? 1 : 0;
  }
}

//! The response cut at `duration`: what a run on that window would have recorded.
StepResponse head(const StepResponse& r, double duration) {
  if (r.duration <= duration) return r;
  StepResponse out = r;
  std::size_t n = 0;
  while (n < r.t.size() && r.t[n] <= duration + 1e-9 * std::max(1.0, duration)) ++n;
  for (std::vector<double>* v : {&out.t, &out.r, &out.y, &out.u, &out.e})
    if (v->size() > n) v->resize(n);
  out.duration = duration;
  return out;
}

}  // namespace

bool settled_in_window(const StepEvaluation& e, double window) {
  const double ts = e.standard.settling_time;
  return std::isfinite(ts) && ts <= window * 2.0 / 3.0;
}

void take_best(TuningResult& result, std::size_t record, const Environment& env,
               const TunerSettings& s) {
  const CycleRecord& c = result.history.at(record);
  result.best_gains = c.gains;
  result.best = c.evaluation, result.best_cost = c.cost;
  if (record >= result.responses.size()) return;
  const StepResponse& r = result.responses[record];
  if (r.duration <= env.settings().duration) return;
  const Trial t = Evaluator(env, s).evaluate(head(r, env.settings().duration), c.gains);
  result.best = t.evaluation, result.best_cost = t.cost;
}

void verify_result(Environment& env, TuningResult& result, const TunerSettings& s) {
  if (result.responses.empty()) return;
  const Evaluator evaluator(env, s, /*estimate_ms=*/true);
  if (!result.safety.resolved) judge_records(result, evaluator, env, s);
  int experiments = 0;
  Verification first;
  StepResponse last, first_last;
  for (const PidGains& gains : candidates(result, s.verification.candidates)) {
    Verification v = verify_gains(env, evaluator, s, result.safety, gains, result.window, last);
    experiments += v.experiments;
    if (!first.ran) first = v, first_last = last;
    if (!v.verified) continue;
    add_identified_margins(v, last, env.settings());
    v.experiments = experiments;
    if (v.gains.kp != result.best_gains.kp || v.gains.ki != result.best_gains.ki ||
        v.gains.kd != result.best_gains.kd) {
      v.reason = "the best gains did not verify (" + first.reason + "): the next best did";
      for (std::size_t i = 0; i < result.history.size(); ++i) {
        const PidGains& g = result.history[i].gains;
        if (result.history[i].window == result.window && g.kp == v.gains.kp &&
            g.ki == v.gains.ki && g.kd == v.gains.kd)
          take_best(result, i, env, s);
      }
    }
    result.verification = v;
    result.experiments += experiments;
    return;
  }
  first.experiments = experiments;
  first.reason = "not verified: " + first.reason;
  add_identified_margins(first, first_last, env.settings());
  result.verification = first;
  result.experiments += experiments;
}

}  // namespace uslc
