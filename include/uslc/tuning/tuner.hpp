#pragma once
//! The online self-learning tuner, the paper's Algorithm 1 (executor-evaluator): each cycle a
//! strategy of the plan proposes gains (tuning/plan.hpp), the guard bounds them (limits,
//! Theorem 1), one experiment runs them, the evaluator judges it and keeps the best, the
//! strategy observes the outcome, and the stop rules are tested (docs/TUNING.md).

#include <array>
#include <limits>
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include "uslc/analysis/loop_margins.hpp"
#include "uslc/metrics/evaluation.hpp"
#include "uslc/safety/gain_limits.hpp"
#include "uslc/safety/theorem1.hpp"
#include "uslc/tuning/coordinate_probes.hpp"
#include "uslc/tuning/environment.hpp"
#include "uslc/tuning/model_proposals.hpp"
#include "uslc/tuning/nlopt_local.hpp"
#include "uslc/tuning/policy_line_search.hpp"
#include "uslc/tuning/residual_trust_region.hpp"
#include "uslc/tuning/restart.hpp"
#include "uslc/tuning/safety.hpp"
#include "uslc/tuning/safety_filter.hpp"

namespace uslc {

//! Stop when done (StopReason::settled): the best's merit improved by less than `tolerance`
//! (relative) over the last `experiments` experiments, and the next proposal's own prediction
//! (a model proposal's J on its model, where there is one) promises no more than that.
struct SettleSettings {
  int experiments = 10;    //!< 0 turns the rule off
  double tolerance = 0.02;
};

//! The final experiment on the learned gains (Verification): the learning window first, grown
//! `growth` times until the 2 % band holds over its last third, up to `max_window` times the
//! case's. While it is enabled learning grows its window by the same rule: a stop with a best
//! that has not settled runs the best again on the grown window and learns on from there.
struct VerificationSettings {
  bool enabled = true;
  double growth = 3.0;
  double max_window = 9.0;
  int candidates = 3;  //!< gains tried, best first, until one verifies
  bool grow_learning_window = true;  //!< learning grows its window too (while enabled)
};

struct TunerSettings {
  // The loop's budget and stop rules.
  int max_cycles = 100;          //!< n of Algorithm 1: experiments at most
  double threshold = 0.01;       //!< J*: stop once the best cost is at or below it
  bool stop_when_target_met = true;  //!< stop once every indicator meets its target

  // The evaluator (Evaluator).
  IndicatorSet indicators = IndicatorSet::paper;
  CostOptions cost;              //!< target, weights, scale; window and amplitude from the run
  //! Robustness: the largest sensitivity peak Ms = max |1/(1 + C G)| a candidate may have, as
  //! estimated from its own response without a model (metrics/sensitivity.hpp). A candidate
  //! whose estimate (or its lower bound, when the peak may lie above the measured band) exceeds
  //! it is rejected however low its cost; an estimate that could not be made (an unsettled or
  //! saturated window) rejects nothing, the cost judges that response. 0 turns the check off.
  double max_sensitivity = 2.0;
  //! The learned loop's largest standard overshoot, a fraction of the step: a candidate whose
  //! response overshoots more ranks behind every one within it (as a too sensitive one does),
  //! however low its cost; the overshoot target alone is only a term of J. Infinite: none (0
  //! means no overshoot). Not a safety bound: such experiments run
  //! (SafetyConstraints::max_overshoot stops those).
  double overshoot_limit = std::numeric_limits<double>::infinity();
  //! What an experiment may do whatever its cost (tuning/safety.hpp): an unsafe one is recorded
  //! so and never becomes the best.
  SafetyConstraints safety;
  //! Every candidate predicted on the identified models before it runs (SafetyFilter).
  SafetyFilterSettings filter;
  SettleSettings settle;
  VerificationSettings verification;

  // The guard every proposal passes (Guard).
  GainLimits limits;             //!< absolute bounds and per-cycle change factor
  std::optional<LipschitzBounds> omega_theta;  //!< project proposals into Theorem 1's region
  double input_gain = 1.0;       //!< w of class (1), for the Theorem 1 projection

  //! How the tuner goes on once the policy's line search has failed (TuningPlan): a local
  //! optimiser over ln K from the best gains, then restarted from the best with twice the step
  //! (NloptLocalSettings::restarts), or probes (CoordinateProbes, re-asking the policy). The
  //! optimiser is NLopt's nelder_mead or bobyqa on the merit, or least_squares: the Gauss–Newton
  //! trust region on the indicator residuals fitted to every experiment (ResidualTrustRegion)
  //! for the first refinement of each descent from a robust best, then Nelder–Mead for the
  //! restarts. The real-time runtime does nelder_mead or probes.
  enum class Refinement { nelder_mead, bobyqa, probes, least_squares };
  // The plan (TuningPlan) and its strategies. The real-time runtime makes no model proposals
  // and has no later descents.
  ModelProposalSettings model;
  PolicyLineSearchSettings policy;
  Refinement refinement = Refinement::least_squares;
  ResidualTrustRegionSettings trust_region;
  NloptLocalSettings nlopt;
  CoordinateProbeSettings probes;
  DescentSettings descents;

  //! Re-learning: once converged, keep running the best gains; learn again when the cost exceeds
  //! max(threshold, best cost) * (1 + relearn_tolerance). 0 disables monitoring.
  int monitor_experiments = 0;
  double relearn_tolerance = 1.0;
  //! Throws std::invalid_argument naming the bad value.
  void validate() const;
};

//! Which part of a run a cycle belongs to (CycleRecord::phase).
enum class Phase {
  learn,    //!< learning from the initial gains
  monitor,  //!< learning has stopped: the best gains run, watched for a plant change
  relearn   //!< learning again after the cost degraded (TunerSettings::monitor_experiments)
};

//! Why learning stopped (TuningResult::stop_reason).
enum class StopReason {
  none,        //!< not stopped (yet)
  threshold,   //!< the best cost is at or below TunerSettings::threshold
  target,      //!< every indicator of the best meets its target
  cycles,      //!< the budget is spent
  stalled,     //!< the plan has nothing more to propose, or a step or scale fell below its minimum
  rule,        //!< a tuning rule was applied (baselines/tuning_rules.hpp)
  fit_failed,  //!< a tuning rule's model fit failed (TuningResult::stop_detail says why)
  settled,     //!< the last experiments stopped paying (SettleSettings): done, target or not
};

std::string_view to_string(Phase phase);
std::string_view to_string(StopReason reason);

struct CycleRecord {
  int cycle = 0;                    //!< experiment index from 0
  PidGains gains;                   //!< gains of this experiment
  StepEvaluation evaluation;        //!< its indicators
  bool diverged = false;            //!< aborted or unstable: a failed cycle
  double cost = 0.0;                //!< J of this experiment
  double cost_std = 0.0;            //!< the noise's standard error in it (0: noise-free)
  bool accepted = false;            //!< became the best so far
  bool too_sensitive = false;       //!< rejected: its estimated Ms exceeds max_sensitivity
  bool over_overshoot_limit = false;  //!< rejected: its overshoot exceeds overshoot_limit
  bool unsafe = false;              //!< broke a safety constraint (or diverged)
  bool aborted = false;             //!< stopped where it crossed a bound
  std::string unsafe_reason;        //!< what it broke ("" when safe)
  double best_cost = 0.0;           //!< J of the best after this cycle
  std::array<double, 3> predicted{};  //!< the policy's output from the best's features
  double step = 0.0;                //!< fraction of the predicted move (policy) or ln factor (explore)
  Move move = Move::policy;         //!< how the next gains were chosen (Move::hold: learning has
                                    //!< stopped, the best gains run for monitoring)
  Refiner refiner = Refiner::none;  //!< for Move::refine: which local optimiser
  std::string identified_model;     //!< for Move::model: the model fitted to the responses so far
  PidGains next;                    //!< the next candidate (after the guard)
  Phase phase = Phase::learn;
  double window = 0.0;              //!< the experiment's window [s] after t0 (0: the case's)
  bool window_grown = false;        //!< the best again on a grown window (the previous Move::grow)
  //! The safety filter on the next candidate (SafetyFilter): the first verdict that failed
  //! (passed: next is as the guard left it), whole proposals it refused before `next`, and the
  //! fraction of the way from the best safe gains where next lies (1: not moved).
  FilterVerdict filtered;
  int filter_refusals = 0;
  double filter_fraction = 1.0;
  std::string filter_adjustment;  //!< SafetyFilter::Outcome::adjustment
};

//! The final experiment(s) on the learned gains (TunerSettings::verification).
struct Verification {
  bool ran = false;
  bool verified = false;     //!< safe, and settled within the window
  std::string reason;        //!< why not verified ("" when verified)
  PidGains gains;            //!< the gains verified (or last tried)
  double window = 0.0;       //!< the verification window [s] (duration - t0)
  //! its indicators (standard: overshoot, rise, 2 % settling), and evaluation.sensitivity: Ms
  //! estimated from the response without a model (metrics/sensitivity.hpp), whatever the
  //! max_sensitivity check
  StepEvaluation evaluation;
  double peak_abs_u = 0.0;
  bool target_met = false;   //!< every indicator of the verified response meets its target
  int experiments = 0;       //!< the verification's own
  //! The gains' margins on a model identified from the verification's last response
  //! (analysis/identification.hpp, then loop_margins: a continuous PID); none when no model
  //! fits (a diverged response), and then margins_why_none says why.
  std::optional<LoopMargins> margins;
  std::string identified_model;  //!< that model ("" when none)
  std::string margins_why_none;
};

struct TuningResult {
  bool converged = false;
  StopReason stop_reason = StopReason::none;
  std::string stop_detail;          //!< for StopReason::fit_failed: what failed
  int cycles = 0;                   //!< learning cycles run
  int experiments = 0;              //!< experiments run (monitoring included)
  PidGains initial_gains;
  StepEvaluation initial;
  double initial_cost = 0.0;
  PidGains best_gains;
  StepEvaluation best;
  double best_cost = 0.0;
  double max_overshoot_during_learning = 0.0;  //!< standard overshoot [%], worst experiment
  int relearn_events = 0;
  //! The learning window at the end [s] after t0 (grown from the case's while the best had not
  //! settled; 0: the case's), and how often it grew. The history's costs are on the window of
  //! their own experiment; best and best_cost on the case's (the best's response cut there).
  double window = 0.0;
  int window_growths = 0;
  SafetyLimits safety;              //!< the constraints in force (defaults resolved)
  int unsafe_experiments = 0;       //!< of history, the verification's not included
  int aborted_experiments = 0;
  //! The safety filter: candidates it moved back or refused (whole proposals), and the model
  //! simulations it ran.
  int filtered_candidates = 0;
  int refused_proposals = 0;
  long filter_predictions = 0;
  Verification verification;
  std::vector<CycleRecord> history;
  std::vector<StepResponse> responses;  //!< one per experiment, same order as history
};

//! What a run achieved, for exit codes: verified, and (unless a rule, which has no target) the
//! threshold or target met, the target by the verified response too.
bool accomplished(const TuningResult& result);

//! The stop reason as reports print it: its name, and what failed for fit_failed.
std::string stop_text(const TuningResult& result);

using CycleCallback = std::function<void(const CycleRecord&)>;

//! J of an evaluation under the settings' indicator set.
double tuning_cost(const StepEvaluation& e, const TunerSettings& settings, double window,
                   double amplitude);

//! The standard error the measurement noise leaves in tuning_cost: each indicator moved by its
//! standard error (StepEvaluation::paper_std, also for the standard set's), the changes of J
//! added in quadrature. 0 for a response that was not denoised.
double tuning_cost_std(const StepEvaluation& e, const TunerSettings& settings, double window,
                       double amplitude);

//! The weighted deviations whose norm is tuning_cost (paper_cost_residuals).
std::array<double, 4> tuning_residuals(const StepEvaluation& e, const TunerSettings& settings,
                                       double window, double amplitude);

//! True when every indicator of the set meets its target.
bool target_met(const StepEvaluation& e, const TunerSettings& settings, double amplitude);

//! The 2 % band holds over the window's last third: settled, not merely passing through (the
//! verification's test, and learning's for growing its window).
bool settled_in_window(const StepEvaluation& evaluation, double window);

//! Makes history[record] the result's best: its gains, and its response judged on the case's
//! window (cut there when the learning window had grown).
void take_best(TuningResult& result, std::size_t record, const Environment& environment,
               const TunerSettings& settings);

//! The final experiments on result.best_gains, then on the next best safe gains of the history
//! while one does not verify (TunerSettings::verification); result.best* follow the gains that
//! verified. Resolves result.safety from the first response when it is not set yet.
void verify_result(Environment& environment, TuningResult& result, const TunerSettings& settings);

//! Runs Algorithm 1 from the initial gains. The returned best gains are never worse (in cost)
//! than the initial ones: the initial experiment is the first best.
TuningResult tune(Environment& environment, const Predictor& policy, LabelSpace labels,
                  const PidGains& initial, const TunerSettings& settings,
                  const CycleCallback& on_cycle = {});

}  // namespace uslc
