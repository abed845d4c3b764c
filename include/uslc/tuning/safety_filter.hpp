#pragma once
//! The safety filter (docs/TUNING.md, "The safety filter"): every candidate, whichever strategy
//! proposed it, is predicted before it runs on the set of models consistent with the
//! experiments so far (analysis/identification.hpp, model_set), and runs only if every model
//! keeps every safety constraint (tuning/safety.hpp) with a margin and the Ms limit. A
//! candidate that fails is moved back along the segment towards the best safe gains until it
//! passes, or else the nearest of its variants that keep some gains at their safe values
//! passes; when none does, the strategy is told and proposes another.
//! While the model cannot be trusted (no fit, fewer than 3 responses, a poor fit, an
//! undetermined set) the fit alone judges a candidate, which may
//! only lie within a trust radius of gains already seen to be safe, a radius that grows with
//! every safe experiment. SafeOpt's rule (Berkenkamp, Krause and Schoellig, 2016) with a
//! dynamic model in place of a Gaussian process.

#include <cmath>
#include <deque>
#include <limits>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include "uslc/analysis/identification.hpp"
#include "uslc/control/pid.hpp"
#include "uslc/experiment/step_experiment.hpp"
#include "uslc/tuning/safety.hpp"

namespace uslc {

struct TunerSettings;

struct SafetyFilterSettings {
  bool enabled = true;
  double confidence = 0.95;  //!< of the model set
  //! A model's predicted overshoot and |u| must stay within (1 - margin) x their bounds, and y
  //! within its bounds less margin x |r|.
  double margin = 0.1;
  int fit_responses = 8;        //!< the latest responses the model is fitted to
  int min_responses = 3;        //!< a trusted fit has at least this many
  double max_fit_error = 0.05;  //!< rms output error (a fraction of |r|) of a trusted fit
  double trust_radius = 0.7;    //!< largest ln step from safe gains while untrusted (ln 2)
  //! The radius grows as r (1 + growth (n - 1)) with n safe experiments seen (n >= 1).
  double trust_growth = 0.5;
  int back_off_steps = 4;       //!< halvings along the segment towards the best safe gains
  int refusals = 8;             //!< whole proposals refused in one cycle before learning stops
  //! Throws std::invalid_argument naming the bad value.
  void validate() const;
};

//! What the constraints read of a response: a bound counts as crossed only over `persistence`
//! samples in a row, so each peak is the largest value held that long.
struct ResponseBounds {
  bool diverged = false;   //!< within the window
  bool unstable = false;   //!< a model's closed loop (its poles), whatever the window shows
  double overshoot = 0.0;  //!< standard, a fraction (0 when undefined)
  double peak_abs_u = 0.0, y_max = 0.0, y_min = 0.0;
};
ResponseBounds response_bounds(const StepResponse& response, int persistence);

//! What the filter found of one candidate.
struct FilterVerdict {
  bool passed = true;
  //! What failed: "diverged", "unstable", "overshoot", "|u|", "y", "Ms", "trust radius".
  std::string constraint;
  double predicted = std::numeric_limits<double>::quiet_NaN();  //!< the worst model's value
  double bound = std::numeric_limits<double>::quiet_NaN();      //!< with the margin
  int model = -1;          //!< which model of the set (0: the fit)
  //! One line: "overshoot 41.2% > 27% on model 3 of 13".
  std::string text() const;
};

class SafetyFilter {
 public:
  //! case_experiment: the case's own settings (the fit's time scale comes from its window).
  SafetyFilter(const TunerSettings& settings, const PidSettings& controller,
               const ExperimentSettings& case_experiment);

  //! An experiment has run: its response joins the fit's data, its gains the safe ones if it
  //! was safe. The limits are the run's (resolved from the first experiment).
  void observe(const StepResponse& response, const PidGains& gains, bool safe,
               const SafetyLimits& limits);
  //! The plant changed (a relearning): everything seen before is forgotten.
  void reset();

  struct Outcome {
    std::optional<PidGains> gains;  //!< to run; nullopt: no point of the segment passed
    FilterVerdict verdict;          //!< the candidate's own (as proposed)
    double fraction = 1.0;          //!< of the way from the safe gains to the candidate
    //! How the gains differ from the candidate: "" (not at all), "1/4 of the way", "Ki kept".
    std::string adjustment;
  };
  //! The gains to run for a candidate, moved back towards `safe` (the best safe gains) when
  //! it fails; on the learning window of `experiment`.
  Outcome filter(const PidGains& safe, const PidGains& candidate,
                 const ExperimentSettings& experiment);
  //! One candidate's verdict, the models corrected at `safe` (gains seen safe).
  FilterVerdict check(const PidGains& safe, const PidGains& gains, const ExperimentSettings& experiment);

  //! The fit calls these gains' closed loop unstable (false without a fit).
  bool unstable_on_fit(const PidGains& gains);
  //! The plant refutes the fit at these gains: their own response on the plant (`observed`, run
  //! under `experiment` over its own window) did not diverge, and the fit's simulation of it
  //! leaves the band the observed output spanned, widened by the step, within that window. (An
  //! open-loop unstable plant: the identification has no unstable structure, and a stable fit
  //! of its closed-loop data may call a loop unstable that the plant held.)
  bool refuted_at(const PidGains& gains, const StepResponse& observed,
                  const ExperimentSettings& experiment);

  bool trusted() const {
    return set_ && set_->determined && fit_ && fit_->rms_error <= s_.max_fit_error &&
           fit_->experiments >= s_.min_responses;
  }
  //! The radius in force while untrusted.
  double trust_radius() const;
  //! Model simulations run so far (its cost).
  long predictions() const { return predictions_; }

 private:
  void refit();
  FilterVerdict check_trust(const PidGains& gains) const;
  //! nullopt for a model the simulator refuses.
  std::optional<ResponseBounds> predict(const TransferFunction& model, const PidGains& gains,
                                        const ExperimentSettings& experiment);
  //! Each model's error at the reference (the best safe gains): nullopt for a model refuted
  //! there (it calls them diverged).
  double ms_of(const TransferFunction& model, const PidGains& gains) const;
  void set_reference(const PidGains& safe, const ExperimentSettings& experiment);
  FilterVerdict judge(const ResponseBounds& predicted, const ResponseBounds& error, int model,
                      const TransferFunction& m, const PidGains& gains) const;

  struct Seen {
    PidGains gains;
    ResponseBounds measured;
  };

  const SafetyFilterSettings& s_;
  double max_sensitivity_;
  PidSettings controller_;
  IdentificationOptions identification_;
  std::deque<StepResponse> responses_;
  std::vector<Seen> safe_;
  std::optional<PidGains> reference_;                 // where the errors below were taken
  std::vector<std::optional<ResponseBounds>> error_;  // per model: measured - predicted
  std::vector<double> reference_ms_;                  // per model: Ms at the reference
  std::vector<bool> reference_unstable_;              // per model: the reference unstable on it
  SafetyLimits limits_;
  std::optional<IdentifiedModel> fit_;
  std::optional<ModelSet> set_;
  bool stale_ = false;  // responses changed since the last fit
  StepResponse buffer_;
  long predictions_ = 0;
};

}  // namespace uslc
