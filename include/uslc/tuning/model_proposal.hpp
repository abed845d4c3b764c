#pragma once
//! Gains proposed from an identified model (analysis/identification.hpp): the tuner's cost J
//! minimised on the model's simulated step experiment, under the tuner's robustness limit on
//! the model's Ms. One proposal costs simulations only; the tuner then runs it as one
//! experiment, and its evaluator decides (docs/TUNING.md, "Model proposals").

#include <array>
#include <optional>

#include "uslc/control/pid.hpp"
#include "uslc/experiment/step_experiment.hpp"
#include "uslc/plant/transfer_function.hpp"
#include "uslc/tuning/tuner.hpp"

namespace uslc {

//! The tuner's residuals (tuning_residuals) measured in an experiment with these gains.
struct MeasuredResiduals {
  PidGains gains;
  std::array<double, 4> residuals{};
};

struct ModelProposal {
  PidGains gains;               //!< N kept from the centre
  double predicted_cost = 0.0;  //!< J on the model
  double predicted_ms = 0.0;    //!< Ms on the model (NaN without a limit)
  int simulations = 0;
};

//! How a model's experiment runs: noise-free; a delayed model in the exact sampled (digital)
//! form, much faster than integrating the analog loop with its delay.
ExperimentSettings model_experiment(const ExperimentSettings& experiment,
                                    const TransferFunction& model);

//! Minimises J on the model over ln K: a log grid of 9^3 points over +-2 decades around the
//! centre (inside the limits' bounds; a gain that is 0 stays 0), BOBYQA on the IAE from the 3
//! lowest-IAE points and on J from those ends and the 12 lowest-J points, then Nelder–Mead on J
//! from the best, each point ranked as the tuner's evaluator does (J if the model's Ms is
//! within ms_limit, behind every such point otherwise; ms_limit 0: no limit). Time scale: Ms's
//! frequency grid. On the batch's true models this lands within 5 % of the benchmark's model
//! optimisation on 32 of 34 plants (docs/TUNING.md).
//!
//! measured: residuals measured in an experiment (the tuner's latest). Given, and both it and
//! the model's response at its gains reach both times, J is taken of the model's residuals
//! plus their error there (measured - model): a zeroth-order modifier, so that the model's
//! optimum moves to where the plant, not the model, meets the targets. J's minima lie where the
//! indicators meet their targets to a fraction of a percent, finer than the fit.
//!
//! warm_start: an earlier proposal of a model fitted to fewer of the same responses. Given,
//! only the local searches on J from it and from the centre run (a refitted model's optimum
//! moves little, and the global stage is most of the cost). nullopt when no point has a
//! finite J within the limit.
std::optional<ModelProposal> propose_from_model(const TransferFunction& model,
                                                const PidSettings& controller,
                                                const ExperimentSettings& experiment,
                                                const TunerSettings& settings,
                                                const PidGains& centre, double ms_limit,
                                                double time_scale,
                                                const std::optional<MeasuredResiduals>& measured = std::nullopt,
                                                const std::optional<PidGains>& warm_start = std::nullopt);

}  // namespace uslc
