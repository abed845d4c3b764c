#include "uslc/metrics/response_shape.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>

#include "uslc/metrics/step_info.hpp"

namespace uslc {

ResponseShape response_shape(std::span<const double> t, std::span<const double> y,
                             std::span<const double> u, double t0, double amplitude) {
  require_samples(t, y, t0, "response_shape");
  if (!u.empty() && u.size() != t.size()) {
    throw std::invalid_argument("response_shape: u has " + std::to_string(u.size()) +
                                " samples but t has " + std::to_string(t.size()));
  }
  return response_shape_unchecked(t, y, u, t0, amplitude);
}

ResponseShape response_shape_unchecked(std::span<const double> t, std::span<const double> y,
                                       std::span<const double> u, double t0,
                                       double amplitude) noexcept {
  ResponseShape s;
  const std::size_t n = t.size();
  const std::size_t first =
      static_cast<std::size_t>(std::lower_bound(t.begin(), t.end(), t0) - t.begin());
  if (first >= n) return s;
  const double tail_start = t.back() - kShapeTailFraction * (t.back() - t[first]);
  double u_sum = 0.0;
  int u_count = 0;
  int last_sign = 0;
  for (std::size_t k = first; k < n; ++k) {
    if (k > first) {
      s.y_variation += std::abs(y[k] - y[k - 1]);
      if (!u.empty()) s.u_variation += std::abs(u[k] - u[k - 1]);
    }
    const double e = amplitude - y[k];
    const int sign = e > 0.0 ? 1 : (e < 0.0 ? -1 : 0);
    if (sign != 0) {
      if (last_sign != 0 && sign != last_sign) ++s.error_sign_changes;
      last_sign = sign;
    }
    if (!u.empty() && t[k] >= tail_start) {
      u_sum += u[k];
      ++u_count;
    }
  }
  if (u_count > 0) s.u_final = u_sum / u_count;
  return s;
}

}  // namespace uslc
