// The standard form is the same controller as the parallel one: C(jw) of both agree at every
// frequency, and the limits (no integral action, no proportional gain) are as documented.

#include <gtest/gtest.h>

#include <cmath>
#include <complex>

#include "uslc/control/pid_forms.hpp"

namespace uslc {
namespace {

std::complex<double> parallel_at(const PidGains& g, double w) {
  const std::complex<double> s(0.0, w);
  return g.kp + g.ki / s + g.kd * g.n * s / (s + g.n);
}

std::complex<double> standard_at(const StandardPidGains& g, double w) {
  const std::complex<double> s(0.0, w);
  return g.kp * (1.0 + 1.0 / (g.ti * s) + g.td * s / (g.tf * s + 1.0));
}

TEST(PidForms, StandardFormIsTheSameController) {
  const PidGains g{2.5, 0.8, 1.7, 40.0};
  const StandardPidGains s = standard_form(g);
  EXPECT_DOUBLE_EQ(s.kp, 2.5);
  EXPECT_DOUBLE_EQ(s.ti, 2.5 / 0.8);
  EXPECT_DOUBLE_EQ(s.td, 1.7 / 2.5);
  EXPECT_DOUBLE_EQ(s.tf, 1.0 / 40.0);
  for (const double w : {1e-3, 0.1, 1.0, 7.0, 40.0, 1e3}) {
    const std::complex<double> a = parallel_at(g, w), b = standard_at(s, w);
    EXPECT_NEAR(std::abs(a - b), 0.0, 1e-12 * std::abs(a)) << "w = " << w;
  }
}

TEST(PidForms, LimitsWithoutIntegralOrProportionalAction) {
  const StandardPidGains pd = standard_form({3.0, 0.0, 0.3, 100.0});
  EXPECT_TRUE(std::isinf(pd.ti) && pd.ti > 0.0);
  EXPECT_DOUBLE_EQ(pd.td, 0.1);
  const StandardPidGains i_only = standard_form({0.0, 1.0, 0.0, 100.0});
  EXPECT_TRUE(std::isnan(i_only.ti));
  EXPECT_TRUE(std::isnan(i_only.td));
  EXPECT_DOUBLE_EQ(i_only.tf, 0.01);
}

}  // namespace
}  // namespace uslc
