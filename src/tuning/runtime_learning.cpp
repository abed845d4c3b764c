#include "uslc/tuning/runtime_learning.hpp"

#include <stdexcept>

namespace uslc::runtime {

template <class Scalar>
Learning<Scalar> learning(const TunerSettings& t) {
  if (t.omega_theta)
    throw std::invalid_argument("runtime learning: Theorem 1 projection (omega_theta) is not implemented");
  if (t.monitor_experiments != 0)
    throw std::invalid_argument("runtime learning: monitoring (monitor_experiments) is not implemented");
  const auto S = [](double v) { return static_cast<Scalar>(v); };
  Learning<Scalar> l;
  l.cost.indicators = t.indicators == uslc::IndicatorSet::paper ? IndicatorSet::paper : IndicatorSet::standard;
  l.cost.scale = t.cost.scale == uslc::CostScale::absolute ? CostScale::absolute : CostScale::relative;
  l.cost.target_overshoot = S(t.cost.target.overshoot);
  l.cost.target_error = S(t.cost.target.error);
  l.cost.target_rise = S(t.cost.target.rise_time);
  l.cost.target_settle = S(t.cost.target.settling_time);
  l.cost.a = S(t.cost.weights.a);
  l.cost.b = S(t.cost.weights.b);
  l.cost.c = S(t.cost.weights.c);
  l.cost.d = S(t.cost.weights.d);
  l.max_cycles = t.max_cycles;
  l.threshold = S(t.threshold);
  l.stop_when_target_met = t.stop_when_target_met;
  l.alpha = S(t.policy.alpha);
  l.initial_step = S(t.policy.initial_step);
  l.step_growth = S(t.policy.step_growth);
  l.step_shrink = S(t.policy.step_shrink);
  l.min_step = S(t.policy.min_step);
  l.explore = t.policy.explore;
  l.explore_below = S(t.policy.explore_below);
  // The runtime's one scale serves its probes and its Nelder–Mead.
  const bool probes = t.refinement == TunerSettings::Refinement::probes;
  l.explore_scale = S(probes ? t.probes.scale : t.nlopt.first_step);
  l.min_explore_scale = S(probes ? t.probes.min_scale : t.nlopt.xtol);
  // least_squares (the offline default) runs as its restarts do, by Nelder–Mead: the residual
  // model needs a store of every experiment, which the fixed-size runtime does not keep.
  if (t.refinement == TunerSettings::Refinement::bobyqa)
    throw std::invalid_argument("runtime learning: BOBYQA refinement is not implemented (nelder_mead or probes)");
  l.refinement = t.refinement == TunerSettings::Refinement::probes ? Refinement::probes : Refinement::nelder_mead;
  l.refine_restarts = t.nlopt.restarts;
  const GainLimits& g = t.limits;
  l.bounds.min = {S(g.min.kp), S(g.min.ki), S(g.min.kd), 0};
  l.bounds.max = {S(g.max.kp), S(g.max.ki), S(g.max.kd), 0};
  l.bounds.max_change_factor = S(g.max_change_factor);
  l.bounds.min_absolute_step = S(g.min_absolute_step);
  return l;
}

template Learning<float> learning<float>(const TunerSettings&);
template Learning<double> learning<double>(const TunerSettings&);

template <class Scalar>
Safety<Scalar> safety(const SafetyConstraints& c, Safety<Scalar> base) {
  c.validate();
  base.max_overshoot = static_cast<Scalar>(c.max_overshoot);
  base.y_min = static_cast<Scalar>(c.y_min);
  base.y_max = static_cast<Scalar>(c.y_max);
  base.max_abs_u = static_cast<Scalar>(c.max_abs_u);
  base.bound_persistence = c.persistence;
  return base;
}

template Safety<float> safety<float>(const SafetyConstraints&, Safety<float>);
template Safety<double> safety<double>(const SafetyConstraints&, Safety<double>);

}  // namespace uslc::runtime
