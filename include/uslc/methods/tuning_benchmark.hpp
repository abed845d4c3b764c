#pragma once
//! The algorithms of `uslc bench tuning` (docs/BENCHMARKS.md, "Tuning"): what one method's run
//! measures, the best cost known for each plant (the reference: an offline optimisation with the
//! model, unconstrained and under Ms <= kBenchRobustMs), how many experiments each method needed
//! to get near it, the medians over plants and the targets met or missed. The app loads the
//! batch, runs the methods, parses flags and prints; what it decides is decided here.

#include <cstddef>
#include <limits>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include "uslc/control/pid.hpp"
#include "uslc/methods/case_runner.hpp"
#include "uslc/plant/plant.hpp"
#include "uslc/plant/transfer_function.hpp"
#include "uslc/tuning/case_file.hpp"
#include "uslc/tuning/tuner.hpp"

namespace uslc {

//! Ms's grid: fine enough for the sharp sensitivity ripples of delayed loops (40 points per
//! decade missed an Ms of 22 by 25 %).
inline constexpr int kBenchMsPointsPerDecade = 2000;
//! The robust view's limit on the model's Ms: uslc's default (TunerSettings::max_sensitivity).
inline constexpr double kBenchRobustMs = 2.0;

//! One method's run on one plant, as the benchmark measures it.
struct MethodOutcome {
  int experiments = 0;
  std::string stop;
  double final_cost = 0.0, iae = 0.0, iae_per_t = 0.0, overshoot = 0.0, ms = 0.0;
  PidGains gains;
  std::vector<double> trace;  //!< best-so-far J after each experiment
  std::optional<int> to_5pct;
  std::optional<int> to_gap;  //!< experiments until 95 % of the gap initial -> best known is closed
  std::optional<int> to_nm;   //!< experiments until Nelder-Mead's final cost is reached
  //! The robust view: best-so-far J over the experiments that did not diverge and whose loop has
  //! Ms <= kBenchRobustMs on the model, +inf before the first; empty for a plant without a model.
  std::vector<double> robust_trace;
  PidGains robust_gains;  //!< the robust best (meaningful only if robust_found())
  double robust_ms = std::numeric_limits<double>::quiet_NaN();
  std::optional<int> robust_to_5pct, robust_to_nm;
  double robust_final_cost() const;
  bool robust_found() const;
};

//! The reference of one plant: the model optimisation's results (optimise_reference).
struct ModelReference {
  double grid_cost = std::numeric_limits<double>::infinity();  //!< the global stage's lowest J
  double cost = std::numeric_limits<double>::infinity();       //!< the lowest J found
  PidGains gains;
  //! Under Ms <= kBenchRobustMs: NaN without a transfer function, +inf if no start was robust.
  double robust_cost = std::numeric_limits<double>::quiet_NaN();
  PidGains robust_gains;
  double robust_ms = std::numeric_limits<double>::quiet_NaN();
};

//! A plant of the benchmark: its case, the methods' outcomes, its reference and what was decided
//! from them (score_plant).
struct BenchPlant {
  TuningCase tuning_case;
  double time_scale = 1.0;              //!< bench_time_scale: for Ms's grid and IAE / T
  std::vector<MethodOutcome> outcomes;  //!< per method, in the order of the methods run
  bool has_model = false;               //!< the plant has a transfer function (Ms is known)
  ModelReference reference;
  //! The lowest of the reference's J and every method's final J (robust: under the Ms limit, NaN
  //! without a model), and who found it.
  double best_known = 0.0;
  std::string best_source;
  double robust_best_known = std::numeric_limits<double>::quiet_NaN();
  std::string robust_best_source;
};

//! The cases' rule: window / 15. Throws std::invalid_argument for a window that is not > 0.
double bench_time_scale(const TuningCase& tuning_case);

//! The same budget and no early stop for every method: each uses all its experiments.
void use_full_budget(TunerSettings& settings, int budget);

//! What one method's run measures on the plant (Ms on its model, the robust trace).
MethodOutcome measure_outcome(const BenchPlant& plant, const CaseRun& run);

//! 1-based index of the first experiment whose best-so-far J is <= level.
std::optional<int> first_at_or_below(const std::vector<double>& trace, double level);
//! The same on a robust trace: the first finite best-so-far J <= level (level may be +inf: then
//! the first robust experiment).
std::optional<int> first_robust_at_or_below(const std::vector<double>& trace, double level);
//! The median of the values that are not NaN; NaN if there is none.
double median(std::vector<double> values);

//! The robust model optimisation's best point.
struct RobustOptimum {
  double cost = std::numeric_limits<double>::infinity();
  PidGains gains;
  double ms = std::numeric_limits<double>::quiet_NaN();
};

//! One run of the robust model optimisation: BOBYQA over ln K from `from` (the box of
//! tune_black_box: +-2 decades inside the tuner's limits; N fixed) for at most `evaluations`
//! simulated experiments, each evaluated as the tuner does, on the merit J if the loop is robust
//! (not diverged, Ms <= kBenchRobustMs on the model) and 1e3 (1 + Ms - kBenchRobustMs) otherwise
//! (above every J of the batch, falling towards the robust region). Keeps the best robust point in
//! best; a start outside the limits runs nothing.
void robust_optimise(const BenchPlant& plant, const Plant& model_plant,
                     const TransferFunction& model, const TunerSettings& settings,
                     const PidGains& from, int evaluations, RobustOptimum& best);

//! The global stage of the reference: every gain set of a log grid of axis^3 points over
//! +-kReferenceGridDecades around a centre (N fixed), inside the tuner's limits, evaluated with
//! the model; the kReferenceGridKeep lowest J (any) and the kReferenceGridKeep lowest J among
//! robust loops (Ms <= kBenchRobustMs, with a transfer function) start the local optimisations.
//! Why: J has many local minima (docs/TUNING.md, second descent), and starts taken only from the
//! methods' results made the best known J depend on which methods and budget were run.
inline constexpr int kReferenceGridAxis = 7, kReferenceQuickGridAxis = 3;
inline constexpr double kReferenceGridDecades = 1.5;
inline constexpr int kReferenceGridKeep = 4;

struct GridStarts {
  std::vector<PidGains> any, robust;                             //!< in ascending J
  double lowest_cost = std::numeric_limits<double>::infinity();  //!< the grid's lowest J
};

//! Throws std::invalid_argument for axis < 2.
GridStarts grid_starts(const BenchPlant& plant, const Plant& model_plant,
                       const TunerSettings& settings, const PidGains& centre, int axis);

//! The expert's robust reference K_ref (training/expert.hpp: min IAE with Ms <= 1.6, overshoot
//! <= 10 %, on the model), with the case's filter N: a start of the model optimisation. nullopt
//! for a plant without a transfer function or if the expert fails. quick: a short expert search.
std::optional<PidGains> expert_reference(const BenchPlant& plant, const Plant& model_plant,
                                         bool quick);

//! The model optimisation of one plant (the best known J's offline part): BOBYQA from the
//! initial gains, from the best gains any method found (plant.outcomes), from K_ref and from the
//! grid's lowest points (kReferenceQuickGridAxis^3 if quick), then Nelder-Mead from each of their
//! ends, each run for `evaluations` experiments. Under Ms <= kBenchRobustMs: robust_optimise from
//! the initial gains, every method's robust best, K_ref and the grid's lowest robust points (each
//! distinct start once). Throws std::invalid_argument for evaluations < 2.
ModelReference optimise_reference(const BenchPlant& plant, const Plant& model_plant,
                                  int evaluations, bool quick);

//! Decides the plant's best known J (the reference and every method's final J, the robust view's
//! likewise, and a robust J below the unconstrained best is the best) and each outcome's
//! experiments to 5 % of it, to 95 % of the gap and to Nelder-Mead's final J (if it ran).
//! `methods` names the outcomes, in order; plant.reference and has_model must be set. Throws
//! std::invalid_argument if the outcomes and the methods do not match.
void score_plant(BenchPlant& plant, std::span<const LearningMethod> methods);

//! Medians over plants of one method's scores. A plant that never got there counts as infinitely
//! many experiments (so a median is +inf if most did not); NaN where there is no value at all.
struct RobustMedians {
  int plants = 0;  //!< the plants with a model (the others have no Ms)
  int plants_with_robust_experiment = 0;
  double experiments_to_5pct = 0.0;
  int reached_5pct = 0;
  double experiments_to_nelder_mead_final = 0.0;
  int reached_nelder_mead_final = 0;
  double final_cost = 0.0, ms = 0.0, max_ms = 0.0;
};
struct MethodMedians {
  std::size_t plants = 0;
  double experiments_to_5pct = 0.0;
  int reached_5pct = 0;
  double experiments_to_95pct_gap = 0.0, experiments_to_nelder_mead_final = 0.0;
  double final_cost = 0.0, iae = 0.0, overshoot = 0.0, ms = 0.0, max_ms = 0.0;
  RobustMedians robust;
};

//! Method `method` (an index into each plant's outcomes) over the plants.
MethodMedians method_medians(const std::vector<const BenchPlant*>& plants, std::size_t method);

//! uslc's median experiments within a fraction of a peer's (a peer that never got there, no
//! median, took more than the budget: uslc's must then be within the fraction of the budget).
struct RatioTarget {
  std::string name, peer;
  std::optional<double> uslc, peer_value;  //!< the finite medians; none if not reached
  double required_ratio = 0.0;
  bool met = false;
};
//! uslc's median experiments to Nelder-Mead's final J at most a third of the budget (issue 4).
struct LimitTarget {
  std::string name;
  std::optional<double> uslc;
  double limit = 0.0;
  bool met = false;
};
//! uslc's final J at or below a tuning rule's on at least the required share of the plants.
struct ShareTarget {
  std::string name;
  int plants_at_or_below = 0;
  std::size_t plants = 0;
  double share = 0.0, required_share = 0.8;
  bool met = false;
};
//! uslc's Ms on the model at most kBenchRobustMs on every plant (max_ms: 1e300 for a plant
//! without a finite Ms).
struct MsTarget {
  std::string name;
  int plants_ok = 0;
  std::size_t plants = 0;
  double max_ms = 0.0;
  bool met = false;
};
//! Only the targets whose methods ran; none without uslc.
struct BenchTargets {
  std::vector<RatioTarget> ratios;
  std::vector<LimitTarget> limits;
  std::vector<ShareTarget> shares;
  std::optional<MsTarget> ms;
};

//! The targets from the scored plants and the medians over all of them (`medians[m]` of
//! `methods[m]`). Throws std::invalid_argument for medians that do not match the methods, plants
//! whose outcomes do not, no plant or a budget < 1.
BenchTargets decide_targets(const std::vector<const BenchPlant*>& plants,
                            std::span<const LearningMethod> methods,
                            const std::vector<MethodMedians>& medians, int budget);

}  // namespace uslc
