#pragma once
//! Continuous state space models and their exact zero-order-hold discretization.

#include <Eigen/Dense>

#include "uslc/plant/transfer_function.hpp"

namespace uslc {

//! x' = A x + B u(t - delay), y = C x + D u(t - delay). Multi-input and multi-output allowed.
struct StateSpace {
  Eigen::MatrixXd a;   //!< n x n
  Eigen::MatrixXd b;   //!< n x m
  Eigen::MatrixXd c;   //!< p x n
  Eigen::MatrixXd d;   //!< p x m
  double delay = 0.0;  //!< input delay [s], common to all inputs

  int states() const { return static_cast<int>(a.rows()); }
  int inputs() const { return static_cast<int>(b.cols()); }
  int outputs() const { return static_cast<int>(c.rows()); }
  //! Throws std::invalid_argument on inconsistent sizes, non-finite entries or negative delay.
  void validate() const;
};

//! A realization of a proper transfer function (controllable canonical form); keeps the delay.
StateSpace to_state_space(const TransferFunction& tf);

//! x[k+1] = Phi x[k] + Gamma0 u[k - delay_samples] + Gamma1 u[k - delay_samples - 1],
//! y[k] = C x[k] + D u[k - delay_samples] (D only when there is no fractional delay; with one,
//! the feedthrough sees u[k - delay_samples - 1]).
//! Exact at the sample instants for a piecewise-constant (ZOH) input, fractional delays included.
struct DiscreteStateSpace {
  Eigen::MatrixXd phi;
  Eigen::MatrixXd gamma0;
  Eigen::MatrixXd gamma1;  //!< zero unless the delay is a fractional number of samples
  Eigen::MatrixXd c;
  Eigen::MatrixXd d;
  int delay_samples = 0;   //!< whole samples of delay: floor(delay / ts)
  double ts = 0.0;         //!< sample time [s]
  //! delay - delay_samples*ts, in [0, ts) [s]; 0 when delay/ts is within 1e-9 of an integer.
  //! If > 0, the feedthrough is y[k] = C x[k] + D u[k - delay_samples - 1].
  double fractional_delay = 0.0;
};

//! Exact ZOH discretization by the matrix exponential of the augmented matrix [[A B],[0 0]].
//! The state is that of sys (same dimension); see docs/PLANTS.md for the delay formulas.
//! Throws std::invalid_argument if ts is not finite and positive.
DiscreteStateSpace discretize_zoh(const StateSpace& sys, double ts);

//! How far the sampled model's DC gain C (I - Phi)^-1 (Gamma0 + Gamma1) + D is from the
//! continuous one D - C A^-1 B, relative to |C| |A^-1 B| + |D| (Frobenius norms): about 1e-15
//! when the matrix exponential is accurate; a large value means the realization lost accuracy
//! (poles decades apart at this sample time). 0 where the comparison does not apply: a pole at
//! (or numerically near) the origin, or a non-finite sampled model (the response diverges).
double zoh_dc_gain_mismatch(const StateSpace& sys, const DiscreteStateSpace& sampled);

}  // namespace uslc
