#pragma once
//! The sensitivity of a loop of a PID on a model, in the frequency domain: what needs both a
//! model and a controller (the expert's reference, the tuner's model proposals, the benchmark).

#include <complex>

#include "uslc/control/pid.hpp"
#include "uslc/plant/transfer_function.hpp"

namespace uslc {

//! G(jw), with the model's delay.
std::complex<double> frequency_response(const TransferFunction& model, double w);
//! (C(jw), the PID's, is control/pid.hpp's.)

//! Max sensitivity Ms = max over a log grid (40 points per decade over 1e-3/T .. 1e3/T) of
//! 1/|1 + C(jw) G(jw)|, G the model with its delay. Infinite for non-finite values.
//! The expert keeps the coarse default (its dataset depends on it); a delayed loop's sharp
//! ripples need a finer grid (uslc bench tuning reports Ms with 2000 points per decade).
double max_sensitivity(const TransferFunction& model, const PidGains& gains, double time_scale,
                       int points_per_decade = 40);

struct Sensitivities {
  double ms = 0.0;   //!< max |S| = max |1/(1 + C G)|
  double mks = 0.0;  //!< max |C S|: the noise-to-control gain [input units / output units]
};

//! Both peaks over the grid of max_sensitivity; infinite for non-finite values.
Sensitivities sensitivities(const TransferFunction& model, const PidGains& gains, double time_scale,
                            int points_per_decade = 40);

}  // namespace uslc
