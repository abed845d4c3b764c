#include "uslc/analysis/loop_sensitivity.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <vector>

namespace uslc {
namespace {

using Complex = std::complex<double>;

Complex polyval(const std::vector<double>& p, Complex s) {
  Complex out = 0.0;
  for (double c : p) out = out * s + c;
  return out;
}

}  // namespace

Complex frequency_response(const TransferFunction& g, double w) {
  const Complex s(0.0, w);
  Complex out = polyval(g.num, s) / polyval(g.den, s);
  if (g.delay > 0.0) out *= std::exp(Complex(0.0, -w * g.delay));
  return out;
}

Sensitivities sensitivities(const TransferFunction& model, const PidGains& gains, double time_scale,
                            int points_per_decade) {
  constexpr int kDecades = 6;
  Sensitivities out;
  for (int i = 0; i <= points_per_decade * kDecades; ++i) {
    const double w = std::pow(10.0, -3.0 + static_cast<double>(i) / points_per_decade) / time_scale;
    const Complex c = frequency_response(gains, w);
    const Complex s = 1.0 / (1.0 + c * frequency_response(model, w));
    const double ms = std::abs(s);
    const double mks = std::abs(c * s);
    if (!std::isfinite(ms) || !std::isfinite(mks)) {
      const double inf = std::numeric_limits<double>::infinity();
      return {inf, inf};
    }
    out.ms = std::max(out.ms, ms);
    out.mks = std::max(out.mks, mks);
  }
  return out;
}

double max_sensitivity(const TransferFunction& model, const PidGains& gains, double time_scale,
                       int points_per_decade) {
  return sensitivities(model, gains, time_scale, points_per_decade).ms;
}

}  // namespace uslc
