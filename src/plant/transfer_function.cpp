#include "uslc/plant/transfer_function.hpp"

#include <cmath>
#include <cstdio>
#include <limits>
#include <string>

namespace uslc {

namespace {

// Removes leading (highest-power) zeros but keeps at least one coefficient.
void strip_leading_zeros(std::vector<double>& p) {
  std::size_t first = 0;
  while (first + 1 < p.size() && p[first] == 0.0) ++first;
  p.erase(p.begin(), p.begin() + static_cast<std::ptrdiff_t>(first));
}

bool all_finite(const std::vector<double>& p) {
  for (double v : p) {
    if (!std::isfinite(v)) return false;
  }
  return true;
}

// %.17g round-trips every double exactly through strtod/from_chars.
std::string format_number(double v) {
  char buffer[40];
  if (v == 0.0) v = 0.0;  // -0 prints as 0: "(-0)/(1)" parses to +0 and would print differently
  std::snprintf(buffer, sizeof buffer, "%.17g", v);
  return buffer;
}

// "c0*s^n + c1*s^(n-1) ... + cn" with signs folded into the operators.
std::string format_polynomial(const std::vector<double>& p) {
  std::string out;
  const std::size_t n = p.size() - 1;
  bool first = true;
  for (std::size_t i = 0; i < p.size(); ++i) {
    const double c = p[i];
    if (c == 0.0 && !(first && i == n)) continue;  // skip zero terms, but never print nothing
    const std::size_t power = n - i;
    if (first) {
      out += format_number(c);
    } else {
      out += c < 0.0 ? " - " : " + ";
      out += format_number(std::fabs(c));
    }
    if (power == 1) {
      out += "*s";
    } else if (power > 1) {
      out += "*s^" + std::to_string(power);
    }
    first = false;
  }
  return out;
}

}  // namespace

TransferFunction TransferFunction::from_coefficients(std::vector<double> num,
                                                     std::vector<double> den, double delay) {
  if (num.empty()) throw std::invalid_argument("transfer function: empty numerator");
  if (den.empty()) throw std::invalid_argument("transfer function: empty denominator");
  if (!all_finite(num))
    throw std::invalid_argument("transfer function: non-finite numerator coefficient");
  if (!all_finite(den)) {
    throw std::invalid_argument("transfer function: non-finite denominator coefficient");
  }
  if (!std::isfinite(delay) || delay < 0.0) {
    throw std::invalid_argument("transfer function: delay must be finite and >= 0, got " +
                                format_number(delay));
  }
  strip_leading_zeros(num);
  strip_leading_zeros(den);
  if (den.size() == 1 && den[0] == 0.0) {
    throw std::invalid_argument("transfer function: denominator is zero");
  }
  const bool zero_numerator = num.size() == 1 && num[0] == 0.0;
  if (!zero_numerator && num.size() > den.size()) {
    throw std::invalid_argument("improper transfer function: numerator degree " +
                                std::to_string(num.size() - 1) + " > denominator degree " +
                                std::to_string(den.size() - 1));
  }
  TransferFunction tf;
  tf.num = std::move(num);
  tf.den = std::move(den);
  tf.delay = delay;
  return tf;
}

int TransferFunction::order() const { return den.empty() ? 0 : static_cast<int>(den.size()) - 1; }

bool TransferFunction::strictly_proper() const {
  const bool zero_numerator = num.size() == 1 && num[0] == 0.0;
  return zero_numerator || num.size() < den.size();
}

double TransferFunction::dc_gain() const {
  if (num.empty() || den.empty()) return std::numeric_limits<double>::quiet_NaN();
  const double n0 = num.back();
  const double d0 = den.back();
  if (d0 != 0.0) return n0 / d0;
  if (n0 == 0.0) return std::numeric_limits<double>::quiet_NaN();
  // Pole at the origin: the sign is that of the limit s -> 0+, i.e. of n0 over the lowest
  // nonzero denominator coefficient.
  double lowest = 0.0;
  for (auto it = den.rbegin(); it != den.rend(); ++it) {
    if (*it != 0.0) {
      lowest = *it;
      break;
    }
  }
  const double inf = std::numeric_limits<double>::infinity();
  return (n0 > 0.0) == (lowest > 0.0) ? inf : -inf;
}

std::string TransferFunction::to_string() const {
  std::string out;
  if (delay > 0.0) {
    out.append("exp(-").append(format_number(delay)).append("*s)*");
  }
  out.append("(").append(format_polynomial(num.empty() ? std::vector<double>{0.0} : num));
  out.append(")/(").append(format_polynomial(den.empty() ? std::vector<double>{1.0} : den));
  out.append(")");
  return out;
}

ParseError::ParseError(std::size_t position, const std::string& message)
    : std::invalid_argument("at position " + std::to_string(position) + ": " + message),
      position_(position) {}

}  // namespace uslc
