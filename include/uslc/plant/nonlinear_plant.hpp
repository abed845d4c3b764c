#pragma once
//! Nonlinear plants x' = f(x, u, t), y = h(x), integrated with Boost.Odeint under ZOH input.

#include <cstddef>
#include <functional>
#include <memory>
#include <string>
#include <vector>

namespace uslc {

//! A general continuous-time plant. Implementations must be copyable through clone(): the batch
//! runner gives every worker its own copy, so derivative() need not be thread-safe.
class ContinuousPlant {
 public:
  virtual ~ContinuousPlant() = default;
  virtual int states() const = 0;
  //! dxdt = f(x, u, t); x and dxdt have states() entries.
  virtual void derivative(const double* x, double u, double t, double* dxdt) = 0;
  //! y = h(x, t).
  virtual double output(const double* x, double t) = 0;
  virtual std::vector<double> initial_state() const = 0;
  virtual std::unique_ptr<ContinuousPlant> clone() const = 0;
  virtual std::string describe() const = 0;  //!< one line for reports
};

//! Accuracy of the adaptive integrator (controlled Dormand-Prince 5(4)).
struct OdeTolerance {
  double absolute = 1e-9;
  double relative = 1e-9;
};

//! Integrates plant from t0 to t1 with u held constant; x is updated in place.
//! Returns false if the state became non-finite.
bool integrate_held_input(ContinuousPlant& plant, std::vector<double>& x, double u, double t0,
                          double t1, const OdeTolerance& tolerance = {});

//! The paper's class, eq. (1)/(6): x1' = x2, x2' = f(x1, x2, t) + w*u, y = x1.
class SecondOrderPlant : public ContinuousPlant {
 public:
  using Function = std::function<double(double x1, double x2, double t)>;
  //! Throws std::invalid_argument if f is empty, w is not finite and positive, or x0 not finite.
  SecondOrderPlant(Function f, double w, double x1_0 = 0.0, double x2_0 = 0.0,
                   std::string description = "x2' = f(x1,x2,t) + w*u");
  int states() const override { return 2; }
  void derivative(const double* x, double u, double t, double* dxdt) override;
  double output(const double* x, double) override { return x[0]; }
  std::vector<double> initial_state() const override { return {x1_0_, x2_0_}; }
  std::unique_ptr<ContinuousPlant> clone() const override;
  std::string describe() const override { return description_; }
  double w() const { return w_; }

 private:
  Function f_;
  double w_, x1_0_, x2_0_;
  std::string description_;
};

//! The longest f expression make_expression_plant accepts [characters].
inline constexpr std::size_t kMaxExpressionLength = 10000;

//! Class (1) with f given as text in x1, x2, t (muParser syntax: sin, cos, exp, ^, ...).
//! Throws std::invalid_argument with muParser's message and position on a bad expression, and
//! on one with side effects (an assignment such as x1=5) or more than one value ("x1, x2"), or
//! longer than kMaxExpressionLength.
std::unique_ptr<SecondOrderPlant> make_expression_plant(const std::string& f_expression, double w,
                                                        double x1_0 = 0.0, double x2_0 = 0.0);

//! Built-in class-(1) plants, all with y = x1 and input gain w.
struct PendulumParameters {
  double omega0_squared = 1.0;  //!< g/l [1/s^2]: f = -omega0^2 sin(x1) - damping*x2
  double damping = 0.5;         //!< [1/s]
  double w = 1.0;               //!< input gain
};
struct DuffingParameters {
  double delta = 0.3;  //!< damping: f = -delta*x2 - alpha*x1 - beta*x1^3
  double alpha = 1.0;
  double beta = 0.5;
  double w = 1.0;
};
struct VanDerPolParameters {
  double mu = 1.0;  //!< f = mu*(1 - x1^2)*x2 - x1
  double w = 1.0;
};
std::unique_ptr<SecondOrderPlant> make_pendulum(const PendulumParameters& p);
std::unique_ptr<SecondOrderPlant> make_duffing(const DuffingParameters& p);
std::unique_ptr<SecondOrderPlant> make_van_der_pol(const VanDerPolParameters& p);

}  // namespace uslc
