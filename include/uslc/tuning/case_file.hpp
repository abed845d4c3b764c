#pragma once
//! Tuning cases as TOML files: the plant, the initial controller, the experiment, the target,
//! the cost weights, the learning method and plant changes during operation.
//! The schema, with every key, default and check, is docs/CASES.md.

#include <array>
#include <cstdint>
#include <filesystem>
#include <limits>
#include <optional>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "uslc/control/pid.hpp"
#include "uslc/experiment/step_experiment.hpp"
#include "uslc/metrics/cost.hpp"
#include "uslc/plant/plant.hpp"
#include "uslc/tuning/safety.hpp"
#include "uslc/tuning/safety_filter.hpp"

namespace uslc {

//! Class (1) of the paper, eq. (1)/(6): x1' = x2, x2' = f(x1, x2, t) + w*u, y = x1.
struct CaseNonlinear {
  std::string f;                    //!< f(x1, x2, t) in muParser syntax
  double w = 1.0;                   //!< input gain, > 0
  std::array<double, 2> x0{0, 0};   //!< initial state [x1, x2]
};

//! A plant: exactly one of transfer_function and nonlinear is set.
struct CasePlant {
  std::optional<std::string> transfer_function;  //!< e.g. "8/(s^2+0.878*s+21.5)"
  std::optional<CaseNonlinear> nonlinear;
  //! Relative bias of every coefficient (LTI) or of w (nonlinear), in [0, 1); 0: the nominal
  //! plant. Drawn by apply_relative_bias from seed.
  double uncertainty = 0.0;
  std::uint64_t seed = 0;  //!< seed of the bias draw
};

//! [controller]: the initial gains and the PID settings other than the gains.
struct CaseController {
  PidGains gains;  //!< kp, ki, kd required; n defaults to 100 [rad/s]
  ControllerMode mode = ControllerMode::continuous;
  double u_min = -std::numeric_limits<double>::infinity();  //!< output limits
  double u_max = std::numeric_limits<double>::infinity();
  AntiWindup anti_windup = AntiWindup::clamping;
  double setpoint_weight_p = 1.0;
  double setpoint_weight_d = 1.0;
  //! Gains held at 0 on purpose (`fixed = ["kd"]`: a PI controller), in the order kp, ki, kd.
  //! Method uslc tunes in ln K: every other gain must start > 0 (run_case refuses it otherwise).
  std::array<bool, 3> fixed{false, false, false};
};

//! [experiment]: the step experiment every learning cycle runs.
struct CaseExperiment {
  double amplitude = 1.0;       //!< reference step
  double t0 = 0.0;              //!< step time [s]
  double duration = 0.0;        //!< window [s] (required)
  double sample_time = 0.0;     //!< [s] (required, or [controller] ts in discrete mode)
  double noise_std = 0.0;       //!< measurement noise
  std::uint64_t noise_seed = 0;
  double noise_time = 0.0;      //!< > 0: coloured noise, this low-pass time constant [s]
  double quantum = 0.0;         //!< > 0: the sensor's resolution [output units]
  double drift = 0.0;           //!< sensor drift [output units / s]
  double disturbance = 0.0;     //!< output step disturbance
  double disturbance_time = std::numeric_limits<double>::infinity();  //!< [s]
  double actuator_min = -std::numeric_limits<double>::infinity();     //!< plant-side saturation
  double actuator_max = std::numeric_limits<double>::infinity();
  double divergence_limit = 1e6;
};

//! [target] and [weights]: what the tuner aims at and the cost J of eq. (4)-(5).
struct CaseTarget {
  IndicatorSet indicators = IndicatorSet::paper;  //!< (metrics/cost.hpp)
  //! The four target values for `indicators`: overshoot (a fraction for both sets), error,
  //! rise_time, settling_time. Default the paper's [0.0055, 0.01, 0.034 s, 0.021 s].
  PaperTarget values;
  CostWeights weights;                  //!< default (0.6, 0.3, 0.2, 0.3)
  CostScale scale = CostScale::absolute;
  double settling_band = 0.02;          //!< standard indicators only: band half-width (fraction)
};

enum class LearningMethod {
  uslc,             //!< Algorithm 1 with the policy network
  nelder_mead,      //!< model-free baselines
  bobyqa,
  random,
  ziegler_nichols,  //!< tuning rules
  simc,
  amigo,
  mrac              //!< model-reference adaptive control
};

//! uslc's refinement after the policy's line search (TunerSettings::Refinement).
enum class CaseRefinement { least_squares, nelder_mead, bobyqa, probes };

//! The one table of the methods' names, as in case files, the CLI (--method, --methods) and JSON;
//! its order is the benchmark's (uslc bench tuning).
inline constexpr std::array<std::pair<std::string_view, LearningMethod>, 8> kLearningMethodNames{{
    {"uslc", LearningMethod::uslc},
    {"nelder-mead", LearningMethod::nelder_mead},
    {"bobyqa", LearningMethod::bobyqa},
    {"random", LearningMethod::random},
    {"ziegler-nichols", LearningMethod::ziegler_nichols},
    {"simc", LearningMethod::simc},
    {"amigo", LearningMethod::amigo},
    {"mrac", LearningMethod::mrac},
}};

//! The one table of the refinements' names ([learning] refinement, --refinement).
inline constexpr std::array<std::pair<std::string_view, CaseRefinement>, 4> kRefinementNames{{
    {"least-squares", CaseRefinement::least_squares},
    {"nelder-mead", CaseRefinement::nelder_mead},
    {"bobyqa", CaseRefinement::bobyqa},
    {"probes", CaseRefinement::probes},
}};

//! The method or refinement of a name in those tables; nullopt for an unknown name.
std::optional<LearningMethod> learning_method_named(std::string_view name);
std::optional<CaseRefinement> refinement_named(std::string_view name);

//! [learning]: how the gains are tuned.
struct CaseLearning {
  LearningMethod method = LearningMethod::uslc;
  int cycles = 100;        //!< at most this many learning cycles (experiments)
  double alpha = 0.1;      //!< step factor of Algorithm 1
  double threshold = 0.01; //!< stop once J < threshold
  //! Stop once every indicator of the best meets its target (TunerSettings::stop_when_target_met).
  bool stop_at_target = true;
  //! uslc's robustness bound: candidates whose Ms estimated from their response exceeds it are
  //! rejected (TunerSettings::max_sensitivity); 0 turns it off.
  double max_sensitivity = 2.0;
  //! TunerSettings::overshoot_limit: the learned loop's largest standard overshoot (fraction);
  //! infinite (the key absent): none. `uslc tune --plant` sets the spec's.
  double overshoot_limit = std::numeric_limits<double>::infinity();
  CaseRefinement refinement = CaseRefinement::least_squares;
  //! uslc's second descent from the best with Kd times this (TunerSettings::
  //! second_start_kd_factor); 0 turns it off.
  double second_start = 4.0;
  //! Kp and Ki times this at that start (TunerSettings::second_start_pi_factor), > 0.
  double second_start_pi = 1.5;
  //! Descents in all, the first included (TunerSettings::descents), >= 1; 1 turns the later
  //! ones off.
  int descents = 6;
  //! Model proposals in a row at most (TunerSettings::model_proposals), 0 to 1000; 0 turns
  //! them off.
  int model_proposals = 8;
  //! Stop when done (TunerSettings::settle): keys settle_experiments (0 turns it off) and
  //! settle_tolerance.
  int settle_experiments = 10;
  double settle_tolerance = 0.02;
  //! The final experiment on the learned gains (TunerSettings::verification): keys verify and
  //! verify_max_window (times the case's window, >= 1).
  bool verify = true;
  double verify_max_window = 9.0;
  //! The policy model file, as written; a relative path is relative to the repository root.
  std::filesystem::path policy = "models/uslc-policy.json";
};

//! One plant change during operation: the plant becomes `plant` before the experiment with
//! 0-based index at_experiment, i.e. when Environment::experiments() == at_experiment.
struct MorphingStep {
  int at_experiment = 0;
  CasePlant plant;  //!< uncertainty and seed default to those of [plant]
};

struct TuningCase {
  std::string source;       //!< the file or source name, as in messages
  std::string name;         //!< top-level name (default: the source's stem)
  std::string description;  //!< top-level description (optional)
  CasePlant plant;
  CaseController controller;
  CaseExperiment experiment;
  CaseTarget target;
  CaseLearning learning;
  //! [safety]: max_overshoot, y_min, y_max, max_abs_u, persistence (TunerSettings::safety), and
  //! max_sensitivity (into learning.max_sensitivity; [learning] max_sensitivity, the old key,
  //! still works, not both).
  SafetyConstraints safety;
  SafetyFilterSettings filter;  //!< [safety] filter, filter_confidence, filter_margin
  std::vector<MorphingStep> morphing;  //!< [morphing] schedule, at_experiment increasing
};

//! Reads and parses a case file. Throws std::invalid_argument "<path>: <problem>" if it cannot
//! be read or is invalid (see parse_case).
TuningCase load_case(const std::filesystem::path& path);

//! Parses a case from TOML text. Throws std::invalid_argument "<source>: <problem>" for TOML
//! syntax errors (with line and column), unknown keys at any level ("unknown key [learning]
//! cyles"), wrong types ("[controller] kp: expected a number, got string"), missing required
//! keys ("[controller] kp: missing"), invalid values (non-positive times, n <= 0, uncertainty
//! outside [0, 1), unknown enum names, a plant that does not parse) and invalid combinations
//! (both or neither of transfer_function and nonlinear, u_min > u_max, ...).
TuningCase parse_case(std::string_view toml_text, std::string_view source_name);

//! The plant of the case with its uncertainty applied (apply_relative_bias with the seed: to
//! every coefficient of a transfer function, to w of a nonlinear plant). Throws
//! std::invalid_argument on an invalid plant.
Plant make_plant(const TuningCase& tuning_case);
Plant make_plant(const CasePlant& plant);

//! The PID settings with the initial gains.
PidSettings make_controller(const TuningCase& tuning_case);

//! The experiment settings (mode from [controller]).
ExperimentSettings make_experiment(const TuningCase& tuning_case);

//! The plant changes as (at_experiment, plant with its uncertainty applied), in order.
std::vector<std::pair<int, Plant>> make_morphing_schedule(const TuningCase& tuning_case);

//! The cost options of the target (window and amplitude from the experiment).
CostOptions make_cost_options(const TuningCase& tuning_case);

//! Names as in case files: "uslc", "nelder-mead", ...; "paper", "standard".
std::string_view to_string(LearningMethod method);
std::string_view to_string(CaseRefinement refinement);
std::string_view to_string(IndicatorSet indicators);

}  // namespace uslc
