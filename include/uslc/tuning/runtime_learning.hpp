#pragma once
//! The real-time runtime's learning settings from the offline tuner's, so that both learn
//! under one definition. Here, above both: the runtime knows nothing of the tuner.

#include "uslc/runtime/self_tuning_pid.hpp"
#include "uslc/tuning/tuner.hpp"

namespace uslc::runtime {

//! The runtime's learning settings from the tuner's (targets, weights, scale, indicator set,
//! step control, exploration, gain limits). Throws std::invalid_argument for settings the
//! runtime does not implement: Theorem 1 projection (omega_theta), monitoring and BOBYQA
//! refinement. The least_squares refinement (the tuner's default) runs as Nelder–Mead, as its
//! restarts do; max_sensitivity is not checked and there is no second descent (docs/RUNTIME.md).
template <class Scalar>
Learning<Scalar> learning(const TunerSettings& tuner);

//! The runtime's safety settings with the tuner's constraints (max_overshoot, y_min, y_max,
//! max_abs_u, persistence; 0 keeps the shared default, safety/experiment_bounds.hpp); the
//! runtime's own emergency limits as in base. Throws std::invalid_argument for bad constraints.
template <class Scalar>
Safety<Scalar> safety(const SafetyConstraints& constraints, Safety<Scalar> base = {});

}  // namespace uslc::runtime
