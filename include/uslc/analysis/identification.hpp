#pragma once
//! A low-order model of an unknown plant, fitted to the closed-loop step experiments the tuner
//! has already run (their sampled u and y): what a model-based tuner such as MATLAB's PID Tuner
//! identifies first. The tuner uses it to propose gains (tuning/model_proposal.hpp); it never
//! sees the plant's true model.
//!
//! The model: G(s) = (c0 + c1 s) exp(-L s) / ((s^2/w^2 + 2 zeta s/w + 1)(T3 s + 1)), or with s
//! for (T3 s + 1) (an integrating plant), whichever fits better. Output error over every usable
//! experiment, each simulated from rest with its recorded u: c0 and c1 enter linearly and are
//! solved for exactly (variable projection); L, w, zeta and T3 come from a log grid and NLopt's
//! BOBYQA from its best points. docs/TUNING.md, "Model proposals".

#include <array>
#include <optional>
#include <span>
#include <vector>

#include "uslc/experiment/step_experiment.hpp"
#include "uslc/plant/transfer_function.hpp"

namespace uslc {

struct IdentifiedModel;

struct IdentificationOptions {
  double time_scale = 1.0;  //!< the plant's rough time scale T0 [s]: the grid is scaled by it
  //! How u acts between samples: held (a digital controller under ZOH, ControllerMode::discrete)
  //! or, for an analog controller sampled at t_k, the mean of u[k] and u[k+1].
  bool held_input = false;
  int local_starts = 3;        //!< BOBYQA runs from the grid's best points
  int local_evaluations = 1000; //!< evaluations per BOBYQA run (at most)
  //! An earlier fit to fewer of the same responses: only BOBYQA from its shape, in its
  //! structure (the grid and the other structure are most of a fit's cost, which grows with
  //! every response). Must come from the same time_scale.
  const IdentifiedModel* warm_start = nullptr;
  //! Throws std::invalid_argument naming the bad value.
  void validate() const;
};

struct IdentifiedModel {
  TransferFunction model;  //!< strictly proper, with its delay
  //! Root-mean-square output error over the fitted samples, as a fraction of the largest |r|.
  double rms_error = 0.0;
  int experiments = 0;     //!< responses used
  int evaluations = 0;     //!< output-error evaluations of the fit
  //! The fit's structure: s for (T3 s + 1). The model may still have no integrator, where
  //! the fit's zero cancels it (a second-order plant).
  bool integrating = false;
  std::array<double, 4> shape{};   //!< L / T0, ln(w T0), ln zeta, ln(T3 / T0) (0 if integrating)
};

//! Fits the model to the responses that are usable: not diverged, at least 20 samples on a
//! uniform grid, starting at rest (|y[0]| <= 5 % of the step). nullopt when none is, or no fit
//! is finite. Deterministic.
std::optional<IdentifiedModel> identify_model(std::span<const StepResponse* const> responses,
                                              const IdentificationOptions& options);

}  // namespace uslc

namespace uslc {

//! Models consistent with the fitted responses, at a confidence level: what a candidate is
//! checked on before it runs (tuning/safety_filter.hpp). The parameters theta = (L / T0,
//! ln(w T0), ln zeta, ln(T3 / T0), c0, c1) (no T3 when integrating) get nonlinear least
//! squares' covariance sigma^2 tau (J'J)^-1 at the fit: sigma^2 = SSE / (N - p), J the output
//! errors' Jacobian, and tau the errors' integrated autocorrelation time, of an AR(1) process
//! with their lag-1 correlation (a fit's errors are mostly the structure's own, far from
//! white: tau samples count as one). The set is the fit
//! and the 2p models at the ends of the confidence ellipsoid's axes, radius
//! sqrt(chi2_p(confidence)): under that covariance they bound the parameters with that
//! confidence along each axis (not a guarantee against a wrong structure). Each end is pulled
//! in along its axis until its own output error lies in the likelihood-ratio region
//! SSE <= SSE_fit (1 + radius^2 tau / (N - p)), where the linearisation would overstate it;
//! an end not inside it 1/16 of the way out, or not finite, is left out.
struct ModelSet {
  std::vector<TransferFunction> models;  //!< the fit first
  double radius = 0.0;                   //!< sqrt(chi2_p(confidence))
  double autocorrelation_time = 1.0;     //!< tau [samples]
  //! False when the data leave a direction of theta undetermined (J'J singular): the set then
  //! holds the fit alone and says nothing about the uncertainty.
  bool determined = false;
};

//! The set of `fitted` (identify_model's, of the same responses and options). nullopt when no
//! response is usable. Throws std::invalid_argument for a confidence outside (0, 1).
std::optional<ModelSet> model_set(std::span<const StepResponse* const> responses,
                                  const IdentifiedModel& fitted, const IdentificationOptions& options,
                                  double confidence);

}  // namespace uslc
