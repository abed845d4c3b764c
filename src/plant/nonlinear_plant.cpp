#include "uslc/plant/nonlinear_plant.hpp"

#include <muParser.h>

#include <boost/numeric/odeint.hpp>
#include <cmath>
#include <cstdio>
#include <exception>
#include <limits>
#include <memory>
#include <stdexcept>
#include <string>
#include <utility>

#include "uslc/support/shown_input.hpp"

namespace uslc {

namespace {

bool all_finite(const std::vector<double>& x) {
  for (double v : x) {
    if (!std::isfinite(v)) return false;
  }
  return true;
}

// Thrown by the observer to stop integrating a state that has already diverged.
struct Diverged {};

std::string format_number(double v) {
  char buffer[40];
  std::snprintf(buffer, sizeof buffer, "%.6g", v);
  return buffer;
}

void require_finite(double v, const char* what) {
  if (!std::isfinite(v)) {
    throw std::invalid_argument(std::string(what) + " must be finite, got " + format_number(v));
  }
}

//! muParser's '=' assigns to a bound variable (x1=5 would overwrite the state in the middle of
//! an ODE step): f must be a pure function of x1, x2, t. Comparisons (==, !=, <=, >=) stay.
void refuse_side_effects(const std::string& expression) {
  if (expression.size() > kMaxExpressionLength) {
    throw std::invalid_argument("bad expression '" + shown_input(expression) +
                                "': " + std::to_string(expression.size()) +
                                " characters, more than " + std::to_string(kMaxExpressionLength));
  }
  for (std::size_t i = 0; i < expression.size(); ++i) {
    if (expression[i] != '=') continue;
    const char before = i > 0 ? expression[i - 1] : '\0';
    const char after = i + 1 < expression.size() ? expression[i + 1] : '\0';
    const bool comparison =
        after == '=' || before == '=' || before == '<' || before == '>' || before == '!';
    if (!comparison) {
      throw std::invalid_argument("bad expression '" + shown_input(expression) +
                                  "': assignment '=' at position " + std::to_string(i) +
                                  " (f must only compute a value; compare with ==)");
    }
  }
}

// f(x1, x2, t) given as muParser text. muParser stores the addresses of the bound variables, so
// the parser and the variables live together on the heap (stable across moves of the functor),
// and a copy builds a fresh parser bound to its own variables.
class ExpressionFunction {
 public:
  explicit ExpressionFunction(std::string expression)
      : state_(std::make_unique<State>(std::move(expression))) {}
  ExpressionFunction(const ExpressionFunction& other)
      : state_(std::make_unique<State>(other.state_->expression)) {}
  ExpressionFunction(ExpressionFunction&&) noexcept = default;
  ExpressionFunction& operator=(const ExpressionFunction& other) {
    if (this != &other) state_ = std::make_unique<State>(other.state_->expression);
    return *this;
  }
  ExpressionFunction& operator=(ExpressionFunction&&) noexcept = default;
  ~ExpressionFunction() = default;

  double operator()(double x1, double x2, double t) const {
    State& s = *state_;
    s.x1 = x1;
    s.x2 = x2;
    s.t = t;
    try {
      return s.parser.Eval();
    } catch (const mu::Parser::exception_type&) {
      return std::numeric_limits<double>::quiet_NaN();  // the integrator reports divergence
    }
  }

 private:
  struct State {
    explicit State(std::string text) : expression(std::move(text)) {
      try {
        parser.DefineVar("x1", &x1);
        parser.DefineVar("x2", &x2);
        parser.DefineVar("t", &t);
        refuse_side_effects(expression);
        parser.SetExpr(expression);
        parser.Eval();  // muParser checks syntax and names lazily, on the first evaluation
        if (parser.GetNumResults() != 1)
          throw std::invalid_argument(
              "bad expression '" + shown_input(expression) + "': one value expected, got " +
              std::to_string(parser.GetNumResults()) + " (comma-separated)");
      } catch (const mu::Parser::exception_type& e) {
        throw std::invalid_argument("bad expression '" + shown_input(expression) +
                                    "': " + shown_input(e.GetMsg()) + " (at position " +
                                    std::to_string(e.GetPos()) + ")");
      }
    }
    std::string expression;
    double x1 = 0.0;
    double x2 = 0.0;
    double t = 0.0;
    mu::Parser parser;
  };
  std::unique_ptr<State> state_;
};

}  // namespace

bool integrate_held_input(ContinuousPlant& plant, std::vector<double>& x, double u, double t0,
                          double t1, const OdeTolerance& tolerance) {
  if (x.size() != static_cast<std::size_t>(plant.states())) {
    throw std::invalid_argument("integrate_held_input: state has " + std::to_string(x.size()) +
                                " entries, plant has " + std::to_string(plant.states()));
  }
  if (!std::isfinite(t0) || !std::isfinite(t1) || t1 < t0) {
    throw std::invalid_argument("integrate_held_input: need finite t0 <= t1, got t0 = " +
                                format_number(t0) + ", t1 = " + format_number(t1));
  }
  if (!(tolerance.absolute > 0.0) || !(tolerance.relative >= 0.0) ||
      !std::isfinite(tolerance.absolute) || !std::isfinite(tolerance.relative)) {
    throw std::invalid_argument("integrate_held_input: tolerances must be finite, absolute > 0");
  }
  if (!std::isfinite(u) || !all_finite(x)) return false;
  if (t1 == t0) return true;

  namespace odeint = boost::numeric::odeint;
  using State = std::vector<double>;
  auto system = [&plant, u](const State& state, State& dxdt, double t) {
    plant.derivative(state.data(), u, t, dxdt.data());
  };
  auto observer = [](const State& state, double) {
    if (!all_finite(state)) throw Diverged{};
  };
  try {
    auto stepper = odeint::make_controlled(tolerance.absolute, tolerance.relative,
                                           odeint::runge_kutta_dopri5<State>());
    odeint::integrate_adaptive(stepper, system, x, t0, t1, t1 - t0, observer);
  } catch (const Diverged&) {
    return false;
  } catch (const std::exception&) {
    return false;  // step-size underflow / too many rejected steps: the state ran away
  }
  return all_finite(x);
}

SecondOrderPlant::SecondOrderPlant(Function f, double w, double x1_0, double x2_0,
                                   std::string description)
    : f_(std::move(f)), w_(w), x1_0_(x1_0), x2_0_(x2_0), description_(std::move(description)) {
  if (!f_) throw std::invalid_argument("SecondOrderPlant: f is empty");
  if (!std::isfinite(w_) || w_ <= 0.0) {
    throw std::invalid_argument("SecondOrderPlant: w must be finite and > 0, got " +
                                format_number(w_));
  }
  require_finite(x1_0_, "SecondOrderPlant: x1_0");
  require_finite(x2_0_, "SecondOrderPlant: x2_0");
}

void SecondOrderPlant::derivative(const double* x, double u, double t, double* dxdt) {
  dxdt[0] = x[1];
  dxdt[1] = f_(x[0], x[1], t) + w_ * u;
}

std::unique_ptr<ContinuousPlant> SecondOrderPlant::clone() const {
  return std::make_unique<SecondOrderPlant>(*this);  // copies f_, re-creating any muParser
}

std::unique_ptr<SecondOrderPlant> make_expression_plant(const std::string& f_expression, double w,
                                                        double x1_0, double x2_0) {
  ExpressionFunction f(f_expression);  // throws std::invalid_argument on a bad expression
  return std::make_unique<SecondOrderPlant>(
      std::move(f), w, x1_0, x2_0, "x2' = " + f_expression + " + " + format_number(w) + "*u");
}

std::unique_ptr<SecondOrderPlant> make_pendulum(const PendulumParameters& p) {
  require_finite(p.omega0_squared, "pendulum: omega0_squared");
  require_finite(p.damping, "pendulum: damping");
  const double omega2 = p.omega0_squared;
  const double damping = p.damping;
  return std::make_unique<SecondOrderPlant>(
      [omega2, damping](double x1, double x2, double) {
        return -omega2 * std::sin(x1) - damping * x2;
      },
      p.w, 0.0, 0.0,
      "pendulum: x2' = -" + format_number(omega2) + "*sin(x1) - " + format_number(damping) +
          "*x2 + " + format_number(p.w) + "*u");
}

std::unique_ptr<SecondOrderPlant> make_duffing(const DuffingParameters& p) {
  require_finite(p.delta, "duffing: delta");
  require_finite(p.alpha, "duffing: alpha");
  require_finite(p.beta, "duffing: beta");
  const double delta = p.delta;
  const double alpha = p.alpha;
  const double beta = p.beta;
  return std::make_unique<SecondOrderPlant>(
      [delta, alpha, beta](double x1, double x2, double) {
        return -delta * x2 - alpha * x1 - beta * x1 * x1 * x1;
      },
      p.w, 0.0, 0.0,
      "duffing: x2' = -" + format_number(delta) + "*x2 - " + format_number(alpha) + "*x1 - " +
          format_number(beta) + "*x1^3 + " + format_number(p.w) + "*u");
}

std::unique_ptr<SecondOrderPlant> make_van_der_pol(const VanDerPolParameters& p) {
  require_finite(p.mu, "van der pol: mu");
  const double mu = p.mu;
  return std::make_unique<SecondOrderPlant>(
      [mu](double x1, double x2, double) { return mu * (1.0 - x1 * x1) * x2 - x1; }, p.w, 0.0, 0.0,
      "van der pol: x2' = " + format_number(mu) + "*(1 - x1^2)*x2 - x1 + " + format_number(p.w) +
          "*u");
}

}  // namespace uslc
