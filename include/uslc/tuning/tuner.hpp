#pragma once
//! The online self-learning tuner, the paper's Algorithm 1 (executor-evaluator): each cycle runs
//! one experiment, the evaluator keeps the best gains and rejects worse candidates, the policy
//! predicts the gain update from the indicators, and limiting protection bounds the step.

#include <array>
#include <functional>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include "uslc/metrics/evaluation.hpp"
#include "uslc/policy/features.hpp"
#include "uslc/policy/model_file.hpp"
#include "uslc/safety/gain_limits.hpp"
#include "uslc/safety/theorem1.hpp"
#include "uslc/tuning/environment.hpp"

namespace uslc {

//! Maps the features of a response to the three outputs of the policy.
using Predictor = std::function<void(std::span<const double, kFeatureCount> features,
                                     std::span<double, 3> output)>;

struct TunerSettings {
  int max_cycles = 100;          //!< n of Algorithm 1: experiments at most
  double threshold = 0.01;       //!< J*: stop once the best cost is at or below it
  bool stop_when_target_met = true;  //!< stop once every indicator meets its target
  double alpha = 0.1;            //!< the label's alpha (paper_delta labels)
  double initial_step = 1.0;     //!< fraction of the predicted move to K* taken at first
  double step_growth = 1.5;      //!< step multiplier after an accepted candidate (at most 1)
  double step_shrink = 0.5;      //!< step multiplier after a rejected candidate
  double min_step = 1.0 / 256;   //!< below this (without exploring) the tuner has stalled
  //! When the policy's step falls below explore_below, probe single gains up and down by
  //! exp(explore_scale), halving the scale after six failed probes; stalled below min_explore_scale.
  bool explore = true;
  //! How the tuner goes on once the policy's line search has failed: a local optimiser over ln K
  //! from the best gains (first step or trust radius explore_scale, converged below
  //! min_explore_scale, then restarted from the best with twice the step, at most
  //! refine_restarts times), or probes (single-gain probes with pattern moves, re-asking the
  //! policy). The optimiser is NLopt's nelder_mead or bobyqa on the merit, or least_squares:
  //! the Gauss–Newton trust region on the indicator residuals fitted to every experiment
  //! (tuning/least_squares_refiner.hpp) for the first refinement from a robust best, then
  //! Nelder–Mead for the restarts. The real-time runtime does nelder_mead or probes.
  enum class Refinement { nelder_mead, bobyqa, probes, least_squares };
  Refinement refinement = Refinement::least_squares;
  int refine_restarts = 3;
  //! A second descent: once the first refinement from the policy's result has converged, the
  //! tuner starts again from the best with Kd times this factor and Kp, Ki times
  //! second_start_pi_factor (within limits' per-cycle change), runs the policy and the
  //! refinement from there, and goes on (Nelder–Mead restarts) from the better of the two.
  //! J has many local minima at the edge where the response stops reaching y*, and they differ
  //! most in Kd (docs/TUNING.md). 0 or 1 turns it off; a controller without D (Kd = 0) never
  //! does it. The real-time runtime does not.
  double second_start_kd_factor = 4.0;
  //! Kp and Ki times this at the second descent's start (within the change limit): more D alone
  //! damps the loop until its response no longer reaches y* (the cliff of J); a little more P
  //! and I keep its speed. Must be > 0; 1 keeps them.
  double second_start_pi_factor = 1.5;
  //! Descents in all, the first included: each further one starts once the last one's
  //! refinement has converged, from that descent's own best with the factors above (so from the
  //! best so far where it won, and further out where it did not); the Nelder–Mead restarts
  //! follow the last, from the best so far. 1 turns them off (as a Kd factor of 0 does). Why 6:
  //! measured on the benchmark batch (docs/TUNING.md).
  int descents = 6;
  //! Model proposals: after the first experiment, fit a low-order model to the episode's
  //! responses (plant/identification.hpp), minimise J on it under a limit on the model's Ms
  //! (tuning/model_proposal.hpp) and run those gains; again, with every response so far, after
  //! each proposal the evaluator accepts, at most model_proposals in a row. The first one it
  //! rejects (or one that would not move the gains) hands over to the policy's descent from the
  //! best. 0 turns them off. The real-time runtime does not make them.
  int model_proposals = 8;
  //! A proposal keeps the model's Ms within this times max_sensitivity (2 when that is off): the
  //! model is only a fit, and a loop whose estimated Ms is above the limit is rejected.
  double model_ms_margin = 0.97;
  double explore_below = 1.0 / 8;
  double explore_scale = 0.5;
  double min_explore_scale = 0.01;
  IndicatorSet indicators = IndicatorSet::paper;
  CostOptions cost;              //!< target, weights, scale; window and amplitude from the run
  GainLimits limits;             //!< absolute bounds and per-cycle change factor
  std::optional<LipschitzBounds> omega_theta;  //!< project proposals into Theorem 1's region
  double input_gain = 1.0;       //!< w of class (1), for the Theorem 1 projection
  //! Robustness: the largest sensitivity peak Ms = max |1/(1 + C G)| a candidate may have, as
  //! estimated from its own response without a model (metrics/sensitivity.hpp). A candidate
  //! whose estimate (or its lower bound, when the peak may lie above the measured band) exceeds
  //! it is rejected however low its cost; an estimate that could not be made (an unsettled or
  //! saturated window) rejects nothing, the cost judges that response. 0 turns the check off.
  double max_sensitivity = 2.0;
  //! Re-learning: once converged, keep running the best gains; learn again when the cost exceeds
  //! max(threshold, best cost) * (1 + relearn_tolerance). 0 disables monitoring.
  int monitor_experiments = 0;
  double relearn_tolerance = 1.0;
  //! Throws std::invalid_argument naming the bad value.
  void validate() const;
};

struct CycleRecord {
  int cycle = 0;                    //!< experiment index from 0
  PidGains gains;                   //!< gains of this experiment
  StepEvaluation evaluation;        //!< its indicators
  bool diverged = false;            //!< aborted or unstable: a failed cycle
  double cost = 0.0;                //!< J of this experiment
  bool accepted = false;            //!< became the best so far
  bool too_sensitive = false;       //!< rejected: its estimated Ms exceeds max_sensitivity
  double best_cost = 0.0;           //!< J of the best after this cycle
  std::array<double, 3> predicted{};  //!< the policy's output from the best's features
  double step = 0.0;                //!< fraction of the predicted move (policy) or ln factor (explore)
  std::string move = "policy";      //!< how the next gains were chosen: "policy", "explore",
                                    //!< "refine", "restart" (a later descent's start),
                                    //!< "model" (a model proposal) or "hold" (learning has
                                    //!< stopped: the best gains, for monitoring)
  std::string refiner;              //!< for "refine": "least-squares", "nelder-mead" or "bobyqa"
  std::string identified_model;     //!< for "model": the model fitted to the responses so far
  PidGains next;                    //!< the next candidate (after limiting)
  std::string phase = "learn";      //!< "learn", "monitor" or "relearn"
};

struct TuningResult {
  bool converged = false;
  std::string stop_reason;          //!< threshold, target, cycles, stalled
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
  std::vector<CycleRecord> history;
  std::vector<StepResponse> responses;  //!< one per experiment, same order as history
};

using CycleCallback = std::function<void(const CycleRecord&)>;

//! J of an evaluation under the settings' indicator set.
double tuning_cost(const StepEvaluation& e, const TunerSettings& settings, double window,
                   double amplitude);

//! The weighted deviations whose norm is tuning_cost (paper_cost_residuals).
std::array<double, 4> tuning_residuals(const StepEvaluation& e, const TunerSettings& settings,
                                       double window, double amplitude);

//! True when every indicator of the set meets its target.
bool target_met(const StepEvaluation& e, const TunerSettings& settings, double amplitude);

//! Runs Algorithm 1 from the initial gains. The returned best gains are never worse (in cost)
//! than the initial ones: the initial experiment is the first best.
TuningResult tune(Environment& environment, const Predictor& policy, LabelSpace labels,
                  const PidGains& initial, const TunerSettings& settings,
                  const CycleCallback& on_cycle = {});

}  // namespace uslc
