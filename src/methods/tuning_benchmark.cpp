#include "uslc/methods/tuning_benchmark.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <stdexcept>
#include <string>
#include <utility>

#include "uslc/analysis/loop_sensitivity.hpp"
#include "uslc/baselines/black_box.hpp"
#include "uslc/metrics/evaluation.hpp"
#include "uslc/training/expert.hpp"
#include "uslc/training/plant_families.hpp"
#include "uslc/tuning/ask_tell.hpp"
#include "uslc/tuning/environment.hpp"
#include "uslc/tuning/evaluator.hpp"

namespace uslc {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

//! J of one simulated experiment, evaluated as the tuner does.
struct ModelRun {
  double cost = kInf;
  bool diverged = false;
};

ModelRun run_on_model(SimulatedEnvironment& env, const PidGains& g, const TunerSettings& t) {
  EvaluationOptions eo;
  eo.cost = t.cost;
  const StepResponse r = env.run(g);
  if (r.diverged) return {kInf, true};
  StepEvaluation ev =
      evaluate_response(r.sampled(), eo);
  return {tuning_cost(ev, t, r.duration - r.t0, r.amplitude), false};
}

SimulatedEnvironment model_environment(const BenchPlant& p, const Plant& plant) {
  return SimulatedEnvironment(plant, make_controller(p.tuning_case),
                              make_experiment(p.tuning_case));
}

bool all_positive(const PidGains& g) { return g.kp > 0 && g.ki > 0 && g.kd > 0; }

bool same_gains(const PidGains& a, const PidGains& b) {
  return a.kp == b.kp && a.ki == b.ki && a.kd == b.kd && a.n == b.n;
}

std::string name_of(LearningMethod m) { return std::string(to_string(m)); }

//! The index of method m among methods, if it ran.
std::optional<std::size_t> index_of(std::span<const LearningMethod> methods, LearningMethod m) {
  const auto it = std::find(methods.begin(), methods.end(), m);
  return it == methods.end() ? std::nullopt : std::optional<std::size_t>(it - methods.begin());
}

std::optional<double> finite(double v) {
  return std::isfinite(v) ? std::optional<double>(v) : std::nullopt;
}

double max_of(const std::vector<double>& v) {
  return v.empty() ? kNaN : *std::max_element(v.begin(), v.end());
}

double count(const std::optional<int>& v) { return v ? double(*v) : kInf; }

void check_outcomes(const BenchPlant& p, std::span<const LearningMethod> methods,
                    const char* what) {
  if (p.outcomes.size() != methods.size())
    throw std::invalid_argument(std::string(what) + ": plant " + p.tuning_case.name + " has " +
                                std::to_string(p.outcomes.size()) + " outcomes for " +
                                std::to_string(methods.size()) + " methods");
}

}  // namespace

double MethodOutcome::robust_final_cost() const {
  return robust_trace.empty() ? kNaN : robust_trace.back();
}
bool MethodOutcome::robust_found() const {
  return !robust_trace.empty() && std::isfinite(robust_trace.back());
}

double bench_time_scale(const TuningCase& tc) {
  const double window = tc.experiment.duration - tc.experiment.t0;
  if (!(std::isfinite(window) && window > 0.0))
    throw std::invalid_argument("bench tuning: case " + tc.name + " has a window of " +
                                std::to_string(window) + " s (duration - t0 must be > 0)");
  return window / 15.0;
}

void use_full_budget(TunerSettings& t, int budget) {
  t.max_cycles = budget;
  t.threshold = 0.0;
  t.stop_when_target_met = false;
  t.verification.enabled = false;  // the bench measures learning; a settled run stops early
}

//! A run that stopped early (settled) keeps its final J for the rest of the budget.
void hold_to_budget(std::vector<double>& trace, int budget) {
  if (!trace.empty() && static_cast<int>(trace.size()) < budget)
    trace.resize(static_cast<std::size_t>(budget), trace.back());
}

MethodOutcome measure_outcome(const BenchPlant& p, const CaseRun& run) {
  MethodOutcome o;
  const TuningResult& r = run.result;
  o.experiments = r.experiments;
  o.stop = stop_text(r);
  o.final_cost = r.best_cost;
  o.gains = r.best_gains;
  o.iae = r.best.integral.iae;
  o.iae_per_t = o.iae / (std::abs(run.experiment.amplitude) * p.time_scale);
  o.overshoot = r.best.standard.overshoot;
  const auto& tf = run.plant.transfer_function();
  o.ms = tf ? max_sensitivity(*tf, r.best_gains, p.time_scale, kBenchMsPointsPerDecade) : kNaN;
  const bool settled = r.stop_reason == StopReason::settled;
  for (const auto& c : r.history) o.trace.push_back(c.best_cost);
  if (settled) hold_to_budget(o.trace, run.tuner.max_cycles);
  if (!tf) return o;
  // Ms only for the experiments that would lower the robust best: the others cannot change the
  // trace, so the result is that of screening every experiment.
  double best = kInf;
  for (const auto& c : r.history) {
    if (!c.diverged && std::isfinite(c.cost) && c.cost < best) {
      const double ms = max_sensitivity(*tf, c.gains, p.time_scale, kBenchMsPointsPerDecade);
      if (ms <= kBenchRobustMs) best = c.cost, o.robust_gains = c.gains, o.robust_ms = ms;
    }
    o.robust_trace.push_back(best);
  }
  if (settled) hold_to_budget(o.robust_trace, run.tuner.max_cycles);
  return o;
}

std::optional<int> first_at_or_below(const std::vector<double>& trace, double level) {
  for (std::size_t e = 0; e < trace.size(); ++e)
    if (trace[e] <= level) return static_cast<int>(e) + 1;
  return std::nullopt;
}

std::optional<int> first_robust_at_or_below(const std::vector<double>& trace, double level) {
  for (std::size_t e = 0; e < trace.size(); ++e)
    if (std::isfinite(trace[e]) && trace[e] <= level) return static_cast<int>(e) + 1;
  return std::nullopt;
}

double median(std::vector<double> v) {
  std::erase_if(v, [](double x) { return std::isnan(x); });
  if (v.empty()) return kNaN;
  std::sort(v.begin(), v.end());
  const std::size_t n = v.size();
  return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

void robust_optimise(const BenchPlant& p, const Plant& plant, const TransferFunction& tf,
                     const TunerSettings& t, const PidGains& from, int evaluations,
                     RobustOptimum& best) {
  const double k0[3] = {from.kp, from.ki, from.kd};
  const GainLimits& l = t.limits;
  const double lo_abs[3] = {l.min.kp, l.min.ki, l.min.kd},
               hi_abs[3] = {l.max.kp, l.max.ki, l.max.kd};
  const double half = std::log(10.0) * BlackBoxOptions{}.box_decades;
  std::array<double, 3> x0{}, lo{}, hi{};
  double step = BlackBoxOptions{}.initial_step;
  for (int i = 0; i < 3; ++i) {
    x0[i] = std::log(k0[i]);
    lo[i] = x0[i] - half, hi[i] = x0[i] + half;
    if (lo_abs[i] > 0.0) lo[i] = std::max(lo[i], std::log(lo_abs[i]));
    hi[i] = std::min(hi[i], std::log(hi_abs[i]));
    if (!(lo[i] <= x0[i] && x0[i] <= hi[i])) return;  // a start outside the limits
    step = std::min(step, 0.49 * (hi[i] - lo[i]));
  }
  SimulatedEnvironment env = model_environment(p, plant);
  AskTellOptimiser opt(AskTellOptimiser::Algorithm::bobyqa, x0, lo, hi, step, 1e-4);
  std::array<double, 3> x{};
  for (int e = 0; e < evaluations && opt.ask(x); ++e) {
    const PidGains g{std::exp(x[0]), std::exp(x[1]), std::exp(x[2]), from.n};
    const ModelRun r = run_on_model(env, g, t);
    const double j = r.cost;
    const double ms = max_sensitivity(tf, g, p.time_scale, kBenchMsPointsPerDecade);
    const bool robust = !r.diverged && std::isfinite(j) && ms <= kBenchRobustMs;
    if (robust && j < best.cost) best = {j, g, ms};
    opt.tell(robust ? j : kTooSensitive * (1.0 + std::max(0.0, std::min(ms, 1e6) - kBenchRobustMs)));
  }
}

GridStarts grid_starts(const BenchPlant& p, const Plant& plant, const TunerSettings& t,
                       const PidGains& centre, int axis) {
  if (axis < 2)
    throw std::invalid_argument("grid_starts: axis must be >= 2, got " + std::to_string(axis));
  SimulatedEnvironment env = model_environment(p, plant);
  const auto& tf = plant.transfer_function();
  std::vector<std::pair<double, PidGains>> any;
  const double c[3] = {centre.kp, centre.ki, centre.kd};
  const GainLimits& l = t.limits;
  const double lo[3] = {l.min.kp, l.min.ki, l.min.kd}, hi[3] = {l.max.kp, l.max.ki, l.max.kd};
  for (int i = 0; i < axis * axis * axis; ++i) {
    const int idx[3] = {i % axis, i / axis % axis, i / (axis * axis)};
    double k[3];
    bool inside = true;
    for (int j = 0; j < 3; ++j) {
      k[j] = c[j] * std::pow(10.0, kReferenceGridDecades * (2.0 * idx[j] / (axis - 1) - 1.0));
      inside = inside && k[j] > 0.0 && k[j] >= lo[j] && k[j] <= hi[j];
    }
    if (!inside) continue;
    const PidGains g{k[0], k[1], k[2], centre.n};
    const ModelRun r = run_on_model(env, g, t);
    if (r.diverged || !std::isfinite(r.cost)) continue;
    any.emplace_back(r.cost, g);
  }
  std::sort(any.begin(), any.end(), [](const auto& a, const auto& b) { return a.first < b.first; });
  GridStarts out;
  if (!any.empty()) out.lowest_cost = any.front().first;
  // Ms in ascending J until kReferenceGridKeep robust points: the same starts as screening every
  // point.
  const std::size_t keep = kReferenceGridKeep;
  for (const auto& [j, g] : any) {
    if (out.any.size() < keep) out.any.push_back(g);
    if (tf && out.robust.size() < keep &&
        max_sensitivity(*tf, g, p.time_scale, kBenchMsPointsPerDecade) <= kBenchRobustMs)
      out.robust.push_back(g);
    if (out.any.size() == keep && (!tf || out.robust.size() == keep)) break;
  }
  return out;
}

std::optional<PidGains> expert_reference(const BenchPlant& p, const Plant& plant, bool quick) {
  const auto& tf = plant.transfer_function();
  if (!tf) return std::nullopt;
  PlantSample sample{PlantFamily::lag_chain, "bench",           plant, *tf, 1.0,
                     p.time_scale,           p.tuning_case.name};
  const auto dc = plant.dc_gain();
  sample.gain = dc && std::isfinite(*dc) && *dc != 0.0 ? std::abs(*dc) : 1.0;
  ExpertOptions eo;
  eo.keep_history = false;
  eo.refine_evaluations = 0;  // stage 2 (the dataset's target) is not needed here
  if (quick) eo.random_starts = 32, eo.local_starts = 1, eo.local_evaluations = 40;
  try {
    PidGains g = run_expert(sample, 1, eo).reference;
    g.n = p.tuning_case.controller.gains.n;  // the case's filter, as every method
    return g;
  } catch (const std::exception&) {
    return std::nullopt;
  }
}

namespace {

//! The unconstrained part of optimise_reference: BOBYQA from every start, then Nelder-Mead from
//! every end (not only the best: more starts then never give a higher J).
void optimise_unconstrained(const BenchPlant& p, const Plant& plant, const TunerSettings& t,
                            const std::vector<PidGains>& starts, ModelReference& ref) {
  PidGains best = starts[0];
  double best_cost = kInf;
  std::vector<PidGains> ends;
  const auto optimise = [&](BlackBoxMethod m, const PidGains& from) {
    if (!all_positive(from)) return;  // a PI from a rule: no log of 0
    SimulatedEnvironment env = model_environment(p, plant);
    const TuningResult r = tune_black_box(env, m, from, t);
    if (r.best_cost < best_cost) best_cost = r.best_cost, best = r.best_gains;
    ends.push_back(r.best_gains);
  };
  for (const auto& s : starts) optimise(BlackBoxMethod::bobyqa, s);
  for (const PidGains& e : std::vector<PidGains>(ends)) optimise(BlackBoxMethod::nelder_mead, e);
  ref.cost = best_cost;
  ref.gains = best;
}

//! The robust part: robust_optimise from each distinct start with positive gains.
void optimise_robust(const BenchPlant& p, const Plant& plant, const TransferFunction& tf,
                     const TunerSettings& t, const std::vector<PidGains>& starts, int evaluations,
                     ModelReference& ref) {
  RobustOptimum robust;
  std::vector<PidGains> tried;
  for (const auto& s : starts) {
    if (!all_positive(s)) continue;  // a PI from a rule: no log of 0
    if (std::any_of(tried.begin(), tried.end(),
                    [&](const PidGains& g) { return same_gains(g, s); }))
      continue;  // deterministic: the same start gives the same run
    tried.push_back(s);
    robust_optimise(p, plant, tf, t, s, evaluations, robust);
  }
  ref.robust_cost = robust.cost;
  ref.robust_gains = robust.gains;
  ref.robust_ms = robust.ms;
}

}  // namespace

ModelReference optimise_reference(const BenchPlant& p, const Plant& plant, int evaluations,
                                  bool quick) {
  if (evaluations < 2)
    throw std::invalid_argument("optimise_reference: evaluations must be >= 2, got " +
                                std::to_string(evaluations));
  const TuningCase& tc = p.tuning_case;
  TunerSettings t = make_tuner_settings(tc);
  use_full_budget(t, evaluations);
  const PidGains initial = make_controller(tc).gains;
  std::vector<PidGains> starts = {initial};
  const auto best_method = std::min_element(
      p.outcomes.begin(), p.outcomes.end(),
      [](const MethodOutcome& a, const MethodOutcome& b) { return a.final_cost < b.final_cost; });
  if (best_method != p.outcomes.end()) starts.push_back(best_method->gains);
  const auto k_ref = expert_reference(p, plant, quick);
  if (k_ref) starts.push_back(*k_ref);
  const GridStarts grid = grid_starts(p, plant, t, k_ref ? *k_ref : initial,
                                      quick ? kReferenceQuickGridAxis : kReferenceGridAxis);
  starts.insert(starts.end(), grid.any.begin(), grid.any.end());
  ModelReference ref;
  ref.grid_cost = grid.lowest_cost;
  optimise_unconstrained(p, plant, t, starts, ref);

  const auto& tf = plant.transfer_function();
  if (!tf) return ref;
  std::vector<PidGains> robust_starts = {initial};
  for (const auto& out : p.outcomes)
    if (out.robust_found()) robust_starts.push_back(out.robust_gains);
  if (k_ref) robust_starts.push_back(*k_ref);
  robust_starts.insert(robust_starts.end(), grid.robust.begin(), grid.robust.end());
  optimise_robust(p, plant, *tf, t, robust_starts, evaluations, ref);
  return ref;
}

namespace {

//! The best known J of the plant and who found it; the robust view's likewise.
void decide_best_known(BenchPlant& p, std::span<const LearningMethod> methods) {
  p.best_known = p.reference.cost;
  p.best_source = "model optimisation";
  for (std::size_t m = 0; m < methods.size(); ++m)
    if (p.outcomes[m].final_cost < p.best_known)
      p.best_known = p.outcomes[m].final_cost, p.best_source = name_of(methods[m]);
  if (!p.has_model) return;
  p.robust_best_known = std::isnan(p.reference.robust_cost) ? kInf : p.reference.robust_cost;
  p.robust_best_source = "model optimisation (Ms <= 2)";
  for (std::size_t m = 0; m < methods.size(); ++m)
    if (p.outcomes[m].robust_final_cost() < p.robust_best_known)
      p.robust_best_known = p.outcomes[m].robust_final_cost(),
      p.robust_best_source = name_of(methods[m]);
  // A robust loop is a loop: if the constrained optimisation beat the unconstrained one, its J is
  // the best known (so robust best known >= best known always).
  if (p.robust_best_known < p.best_known)
    p.best_known = p.robust_best_known, p.best_source = p.robust_best_source;
}

}  // namespace

void score_plant(BenchPlant& p, std::span<const LearningMethod> methods) {
  check_outcomes(p, methods, "score_plant");
  decide_best_known(p, methods);
  const auto nm = index_of(methods, LearningMethod::nelder_mead);
  for (auto& out : p.outcomes) {
    if (out.trace.empty()) continue;
    out.to_5pct = first_at_or_below(out.trace, 1.05 * p.best_known);
    out.to_gap =
        first_at_or_below(out.trace, p.best_known + 0.05 * (out.trace.front() - p.best_known));
    if (nm) out.to_nm = first_at_or_below(out.trace, p.outcomes[*nm].final_cost);
    if (!p.has_model) continue;
    out.robust_to_5pct = first_robust_at_or_below(out.robust_trace, 1.05 * p.robust_best_known);
    // Nelder-Mead without a robust experiment: its robust final is +inf, any robust one reaches it.
    if (nm)
      out.robust_to_nm =
          first_robust_at_or_below(out.robust_trace, p.outcomes[*nm].robust_final_cost());
  }
}

namespace {

RobustMedians robust_medians(const std::vector<const BenchPlant*>& plants, std::size_t m) {
  std::vector<double> e, nm, c, ms;
  RobustMedians r;
  for (const auto* p : plants) {
    if (!p->has_model) continue;
    const MethodOutcome& o = p->outcomes.at(m);
    ++r.plants;
    e.push_back(count(o.robust_to_5pct)), nm.push_back(count(o.robust_to_nm));
    r.reached_5pct += o.robust_to_5pct.has_value(),
        r.reached_nelder_mead_final += o.robust_to_nm.has_value();
    r.plants_with_robust_experiment += o.robust_found();
    c.push_back(o.robust_final_cost());
    if (o.robust_found()) ms.push_back(o.robust_ms);
  }
  r.experiments_to_5pct = median(e);
  r.experiments_to_nelder_mead_final = median(nm);
  r.final_cost = median(c);
  r.ms = median(ms);
  r.max_ms = max_of(ms);
  return r;
}

}  // namespace

MethodMedians method_medians(const std::vector<const BenchPlant*>& plants, std::size_t m) {
  std::vector<double> e, gap, nm, c, iae, os, ms;
  MethodMedians r;
  r.plants = plants.size();
  for (const auto* p : plants) {
    const MethodOutcome& o = p->outcomes.at(m);
    e.push_back(count(o.to_5pct)), gap.push_back(count(o.to_gap)), nm.push_back(count(o.to_nm));
    r.reached_5pct += o.to_5pct.has_value();
    c.push_back(o.final_cost), iae.push_back(o.iae_per_t), os.push_back(o.overshoot),
        ms.push_back(o.ms);
  }
  r.experiments_to_5pct = median(e);
  r.experiments_to_95pct_gap = median(gap);
  r.experiments_to_nelder_mead_final = median(nm);
  r.final_cost = median(c);
  r.iae = median(iae);
  r.overshoot = median(os);
  r.ms = median(ms);
  r.max_ms = max_of(ms);
  r.robust = robust_medians(plants, m);
  return r;
}

namespace {

constexpr std::pair<LearningMethod, double> kPeerRatios[] = {{LearningMethod::nelder_mead, 1.0 / 3},
                                                             {LearningMethod::bobyqa, 0.5}};

//! uslc's median within the fraction of the peer's, or of the budget if the peer has none.
RatioTarget ratio_target(std::string name, LearningMethod peer, double uslc, double other,
                         double fraction, int budget) {
  RatioTarget r{std::move(name), name_of(peer), finite(uslc), finite(other), fraction, false};
  r.met = r.uslc && *r.uslc <= fraction * (r.peer_value ? *r.peer_value : double(budget));
  return r;
}

LimitTarget third_of_budget(std::string name, double uslc, int budget) {
  LimitTarget t{std::move(name), finite(uslc), budget / 3.0, false};
  t.met = t.uslc && *t.uslc <= t.limit;
  return t;
}

ShareTarget share_target(const std::vector<const BenchPlant*>& plants, std::size_t u,
                         std::size_t rule, LearningMethod r) {
  ShareTarget t;
  t.name = "final_cost_vs_" + name_of(r);
  for (const auto* p : plants)
    t.plants_at_or_below += p->outcomes[u].final_cost <= p->outcomes[rule].final_cost;
  t.plants = plants.size();
  t.share = double(t.plants_at_or_below) / double(plants.size());
  t.met = t.share >= t.required_share;
  return t;
}

MsTarget ms_target(const std::vector<const BenchPlant*>& plants, std::size_t u) {
  MsTarget t;
  t.name = "uslc_ms_at_most_2";
  for (const auto* p : plants) {
    const double ms = p->outcomes[u].ms;
    t.plants_ok += ms <= kBenchRobustMs;
    t.max_ms = std::max(t.max_ms, std::isfinite(ms) ? ms : 1e300);
  }
  t.plants = plants.size();
  t.met = t.plants_ok == int(plants.size());
  return t;
}

}  // namespace

BenchTargets decide_targets(const std::vector<const BenchPlant*>& plants,
                            std::span<const LearningMethod> methods,
                            const std::vector<MethodMedians>& medians, int budget) {
  if (medians.size() != methods.size())
    throw std::invalid_argument("decide_targets: " + std::to_string(medians.size()) +
                                " medians for " + std::to_string(methods.size()) + " methods");
  if (budget < 1)
    throw std::invalid_argument("decide_targets: budget must be >= 1, got " +
                                std::to_string(budget));
  if (plants.empty()) throw std::invalid_argument("decide_targets: no plant");
  for (const auto* p : plants) check_outcomes(*p, methods, "decide_targets");
  BenchTargets out;
  const auto u = index_of(methods, LearningMethod::uslc);
  if (!u) return out;
  const MethodMedians& mu = medians[*u];
  for (const auto& [peer, fraction] : kPeerRatios)
    if (const auto i = index_of(methods, peer))
      out.ratios.push_back(ratio_target("experiments_to_5pct_vs_" + name_of(peer), peer,
                                        mu.experiments_to_5pct, medians[*i].experiments_to_5pct,
                                        fraction, budget));
  if (index_of(methods, LearningMethod::nelder_mead))
    out.limits.push_back(third_of_budget("reaches_nelder_mead_final_in_a_third",
                                         mu.experiments_to_nelder_mead_final, budget));
  for (const LearningMethod rule : {LearningMethod::simc, LearningMethod::amigo})
    if (const auto r = index_of(methods, rule))
      out.shares.push_back(share_target(plants, *u, *r, rule));
  // The robust view's targets: the same ratios, on the robust counts.
  for (const auto& [peer, fraction] : kPeerRatios)
    if (const auto i = index_of(methods, peer))
      out.ratios.push_back(ratio_target("robust_experiments_to_5pct_vs_" + name_of(peer), peer,
                                        mu.robust.experiments_to_5pct,
                                        medians[*i].robust.experiments_to_5pct, fraction, budget));
  if (index_of(methods, LearningMethod::nelder_mead))
    out.limits.push_back(third_of_budget("robust_reaches_nelder_mead_final_in_a_third",
                                         mu.robust.experiments_to_nelder_mead_final, budget));
  out.ms = ms_target(plants, *u);
  return out;
}

}  // namespace uslc
