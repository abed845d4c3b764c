#pragma once
// The embedded tests' loop: the runtime in Scalar precision on G1 = 8/(s^2+0.878 s+21.5)
// (eq. 25) at 1 kHz, the plant itself in double by RK4 (the world is not a float).
#include "uslc/runtime/self_tuning_pid.hpp"
#include "uslc_policy_data.hpp"

namespace uslc_embedded {

namespace rt = uslc::runtime;

struct G1Plant {
  double x1 = 0, x2 = 0;
  double output() const { return x1; }
  void advance(double u, double h) {
    auto f = [u](double a, double b, double& da, double& db) {
      da = b;
      db = -21.5 * a - 0.878 * b + 8.0 * u;
    };
    double k1a, k1b, k2a, k2b, k3a, k3b, k4a, k4b;
    f(x1, x2, k1a, k1b);
    f(x1 + 0.5 * h * k1a, x2 + 0.5 * h * k1b, k2a, k2b);
    f(x1 + 0.5 * h * k2a, x2 + 0.5 * h * k2b, k3a, k3b);
    f(x1 + h * k3a, x2 + h * k3b, k4a, k4b);
    x1 += h / 6 * (k1a + 2 * k2a + 2 * k3a + k4a);
    x2 += h / 6 * (k1b + 2 * k2b + 2 * k3b + k4b);
  }
};

//! cases/g1-paper.toml as runtime settings: gains (90, 3, 1), N = 100, 2 s windows, the paper's
//! target and weights, 1 kHz.
template <class Scalar>
rt::Settings<Scalar> g1_settings() {
  rt::Settings<Scalar> s;
  s.pid.gains = {Scalar(90), Scalar(3), Scalar(1), Scalar(100)};
  s.sample_time = Scalar(1e-3);
  s.amplitude = Scalar(1);
  s.window = Scalar(2);
  return s;
}

inline constexpr int kG1Capacity = 2045;  // >= required_capacity(g1_settings())

}  // namespace uslc_embedded
