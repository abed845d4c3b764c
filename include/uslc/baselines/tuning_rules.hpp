#pragma once
//! Classical tuning rules from a first-order-plus-dead-time (FOPDT) model K e^{-Ls}/(Ts+1) fitted
//! to one step experiment run through the Environment: Ziegler-Nichols (step response), SIMC
//! (Skogestad 2003) and AMIGO (Astrom-Hagglund 2004). docs/BASELINES.md.

#include <span>

#include "uslc/tuning/tuner.hpp"

namespace uslc {

//! K e^{-Ls}/(Ts+1).
struct FopdtModel {
  double gain = 0.0;           //!< K [output units / input units]
  double time_constant = 0.0;  //!< T [s]
  double delay = 0.0;          //!< L [s]
  double rms_error = 0.0;      //!< RMS of y - y_model over the fitted samples [output units]
};

//! Fits an FOPDT model to an experiment's input and output: the model driven by the recorded u
//! (linearly interpolated, delayed, exact first-order step at each sample's midpoint value) must
//! reproduce y - y(0). K by linear least squares for each (T, L); (ln T, L) by a 24 x 24 grid over
//! T in [ts, 10 window], L in [0, window / 2] and an LN_BOBYQA refinement. Open- or closed-loop
//! data alike (a closed loop's u carries the excitation). Throws std::invalid_argument for fewer
//! than 10 samples, mismatched arrays, or an input that never moves.
FopdtModel fit_fopdt(std::span<const double> t, std::span<const double> u,
                     std::span<const double> y);

enum class TuningRule {
  ziegler_nichols,  //!< Kp = 1.2 T/(K L), Ti = 2 L, Td = L/2
  simc,             //!< PI: Kp = T/(K (tc + L)), Ti = min(T, 4 (tc + L)), tc = L
  amigo             //!< Kp = (0.2 + 0.45 T/L)/K, Ti = L (0.4 L + 0.8 T)/(L + 0.1 T), Td = 0.5 L T/(0.3 L + T)
};

//! The rule's gains (Ki = Kp/Ti, Kd = Kp Td) for the model, with filter n. Throws
//! std::invalid_argument for K <= 0, T <= 0 or L <= 0 (the rules divide by L), or non-finite values.
PidGains rule_gains(TuningRule rule, const FopdtModel& model, double n);

//! Experiment 0 runs the initial gains; an FOPDT model is fitted to its (u, y); experiment 1 runs
//! the rule's gains (with L floored at max(T/20, sample time): a fit with L ~ 0 would ask for
//! unbounded gain) clamped to the absolute bounds of settings.limits. Two experiments; the best
//! of the two is returned (never worse than the initial). If the fit or the rule fails (e.g.
//! K <= 0) only experiment 0 runs and stop_reason says why ("fit failed: ...").
TuningResult tune_by_rule(Environment& environment, TuningRule rule, const PidGains& initial,
                          const TunerSettings& settings, const CycleCallback& on_cycle = {});

//! The model fitted by the last tune_by_rule call is also returned here, for reports.
struct RuleRun {
  TuningResult result;
  FopdtModel model;      //!< the fit (zeros if it failed)
  bool fitted = false;
};
RuleRun run_tuning_rule(Environment& environment, TuningRule rule, const PidGains& initial,
                        const TunerSettings& settings, const CycleCallback& on_cycle = {});

}  // namespace uslc
