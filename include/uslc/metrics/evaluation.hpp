#pragma once
//! Every indicator of one sampled step response at once: standard, paper, integral, cost.

#include <optional>

#include "uslc/metrics/cost.hpp"
#include "uslc/metrics/integral_criteria.hpp"
#include "uslc/metrics/noise.hpp"
#include "uslc/metrics/paper_indicators.hpp"
#include "uslc/metrics/response_shape.hpp"
#include "uslc/metrics/sampled_response.hpp"
#include "uslc/metrics/sensitivity.hpp"
#include "uslc/metrics/step_info.hpp"

namespace uslc {

struct EvaluationOptions {
  StepInfoOptions step_info;
  CostOptions cost;                   //!< window and amplitude are taken from the response
  std::optional<double> steady_state; //!< known final value (LTI model), else the final sample
  std::optional<SensitivityOptions> sensitivity;  //!< set: also estimate Ms (off: it costs time)
  //! Estimated noise above this fraction of |amplitude|: every indicator reads denoise(y).
  //! Infinity reads y as it is.
  double noise_threshold = kNoiseThreshold;
};

struct StepEvaluation {
  StandardStepInfo standard;
  PaperIndicators paper;
  IntegralCriteria integral;
  ResponseShape shape;
  double cost = 0.0;  //!< J of eq. (4)-(5)
  std::optional<SensitivityEstimate> sensitivity;  //!< if options.sensitivity was set
  double noise_std = 0.0;  //!< estimate_noise_std of the measured y [output units]
  bool denoised = false;   //!< above the threshold: the indicators read the denoised y
  //! The standard errors the noise leaves in the paper's indicators (all 0 when not denoised):
  //! of the overshoot from the peak's and the end's, of the error from the end's, of a crossing
  //! time from the level's over the slope there (0 for a level not reached).
  PaperIndicators paper_std{0.0, 0.0, 0.0, 0.0};
};

//! A diverged response has NaN standard indicators and the diverged penalty in the cost, and is
//! never denoised.
StepEvaluation evaluate_response(const SampledResponse& response, const EvaluationOptions& options);

}  // namespace uslc
