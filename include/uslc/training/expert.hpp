#pragma once
//! The expert: an optimiser with model access that finds, for one sampled plant, an achievable
//! target phi* and the gains K* that meet it (the paper's "high-performing reference
//! controllers", Section 3.3). Two stages, both in log-gain space (NLopt):
//!  1. reference: K_ref = argmin IAE subject to robustness (max sensitivity Ms <= 1.6 from the
//!     LTI model or the linearisation, overshoot <= 10 %), by seeded random starts and LN_BOBYQA;
//!  2. target: phi* = the paper indicators of K_ref's response (overshoot floored at 0.5 %),
//!     K* = argmin J(K; phi*) (eq. 4-5, relative scale), LN_BOBYQA from K_ref.
//! Experiment settings scale with the plant's time scale and then with K_ref's phi_tt.

#include <cstdint>
#include <vector>

#include "uslc/analysis/loop_sensitivity.hpp"
#include "uslc/control/pid.hpp"
#include "uslc/experiment/step_experiment.hpp"
#include "uslc/metrics/cost.hpp"
#include "uslc/training/plant_families.hpp"

namespace uslc {

struct ExpertOptions {
  int samples = 1500;               //!< samples per experiment (window / sample time + 1)
  double reference_window = 40.0;   //!< stage-1 window, in plant time scales T
  double target_window = 30.0;      //!< final window, in multiples of K_ref's phi_tt
  double filter_factor = 20.0;      //!< derivative filter N = filter_factor / T [rad/s]
  double max_sensitivity = 1.6;     //!< robustness bound on Ms = max |1/(1 + C G)|
  double overshoot_limit = 0.10;    //!< stage-1 overshoot bound (standard overshoot, fraction)
  //! Stage-1 bound on the noise gain max |C S| times g (see gains_from_normalised): a scale-free
  //! bound on control effort (u's initial kick is at most this times the steady-state u).
  double max_noise_gain = 100.0;
  double overshoot_floor = 0.005;   //!< phi_sigma* is at least this (fraction)
  double gain_box_decades = 3.0;    //!< normalised gains stay within 10^(+-this)
  int random_starts = 128;          //!< stage 1: seeded uniform points in the gain box
  int local_starts = 4;             //!< stage 1: BOBYQA runs from the best distinct points
  int local_evaluations = 100;      //!< stage 1: evaluations per BOBYQA run
  int refine_evaluations = 100;     //!< stage 2: evaluations of the BOBYQA refinement
  double refine_box_decades = 1.0;  //!< stage 2: K* within 10^(+-this) of K_ref
  bool keep_history = true;         //!< record every evaluation in ExpertResult::history
  CostWeights weights;              //!< a, b, c, d of eq. (5)
  //! Throws std::invalid_argument naming the bad value.
  void validate() const;
};

//! One evaluation of the expert's search: the "historical expert optimisation" record.
struct ExpertIterate {
  int stage = 0;           //!< 0: random start, 1: reference BOBYQA, 2: target refinement
  PidGains gains;          //!< the gains tried
  double objective = 0.0;  //!< stage 0/1: penalised IAE / T; stage 2: J(K; phi*)
};

struct ExpertResult {
  PidGains reference;                //!< K_ref (stage 1)
  double reference_objective = 0.0;  //!< its penalised IAE / T
  double reference_sensitivity = 0.0;  //!< its Ms (model or linearisation)
  PidGains best;                     //!< K* (stage 2)
  double best_cost = 0.0;            //!< J(K*; phi*), relative scale
  PaperTarget target;                //!< phi* (error as a fraction of the step)
  ExperimentSettings settings;       //!< the experiment of the target, K* and dataset rows
  CostOptions cost;                  //!< relative-scale cost with target phi* and weights
  int evaluations = 0;               //!< step experiments run (stage-1 shortcuts included)
  std::vector<ExpertIterate> history;  //!< every evaluation, in order (if keep_history)
};

//! Gains from normalised log10 gains x: Kp = 10^x0 / g, Ki = 10^x1 / (g T), Kd = 10^x2 T / g,
//! with g = min(|G(0)|, |G(j/T)|) of the sample's model (the finite, nonzero one of the two if
//! only one is) and T its time scale; N from the options.
PidGains gains_from_normalised(const PlantSample& sample, const double* x,
                               const ExpertOptions& options) noexcept;

//! The experiment of stage 1: window reference_window * T, options.samples samples. Delayed
//! LTI plants run in discrete mode (the exact sampled plant with its delay under a digital PID),
//! all others in continuous mode.
ExperimentSettings reference_settings(const PlantSample& sample, const ExpertOptions& options);

//! Stage 1's objective: IAE/(|r| T) times (1 + 1000 max(0, Ms - Ms_max)^2 + 100 max(0, os -
//! os_max)^2 + 10 max(0, Mks g / Mks_max - 1)^2); an unstable loop (closed-loop poles for a delay-free LTI plant, divergence
//! otherwise) costs 1e3 (1 + T max Re(pole)) or 1e4. buffer is reused between calls.
double reference_objective(const PlantSample& sample, const PidGains& gains,
                           const ExperimentSettings& settings, const ExpertOptions& options,
                           StepResponse& buffer);

//! J(K; phi*) of eq. (4)-(5) for the response of gains under settings. buffer is reused.
double target_cost(const Plant& plant, const PidGains& gains, const ExperimentSettings& settings,
                   const CostOptions& cost, StepResponse& buffer);

//! Runs both stages; deterministic for a given sample, seed and options. Throws
//! std::invalid_argument for invalid options.
ExpertResult run_expert(const PlantSample& sample, std::uint64_t seed,
                        const ExpertOptions& options = {});

//! True if the closed loop is unstable: by its poles for a delay-free LTI plant, otherwise if
//! the response diverged or its error envelope over the last fifth of the window exceeds that
//! of the fifth before and 5 % of the step.
bool closed_loop_unstable(const PlantSample& sample, const PidGains& gains,
                          const StepResponse& response);

}  // namespace uslc
