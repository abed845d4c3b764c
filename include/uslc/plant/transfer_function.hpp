#pragma once
//! Rational transfer functions with an optional input delay, and their text parser.

#include <cstddef>
#include <stdexcept>
#include <string>
#include <string_view>
#include <vector>

namespace uslc {

//! G(s) = num(s)/den(s) * exp(-delay*s), single input, single output.
struct TransferFunction {
  std::vector<double> num;  //!< numerator coefficients, highest power of s first
  std::vector<double> den;  //!< denominator coefficients, highest power of s first
  double delay = 0.0;       //!< input delay L [s]

  //! Validated construction: strips leading zeros, requires finite coefficients, a nonzero
  //! denominator, a proper function (deg num <= deg den) and a finite delay >= 0.
  //! Throws std::invalid_argument naming the problem.
  static TransferFunction from_coefficients(std::vector<double> num, std::vector<double> den,
                                            double delay = 0.0);

  int order() const;               //!< degree of the denominator
  bool strictly_proper() const;    //!< deg num < deg den
  double dc_gain() const;          //!< G(0); +-inf for a pole at the origin, NaN for 0/0
  std::string to_string() const;   //!< readable text that parse_transfer_function accepts
};

//! A syntax or semantic error in a transfer-function text; position is the 0-based offset.
class ParseError : public std::invalid_argument {
 public:
  ParseError(std::size_t position, const std::string& message);
  std::size_t position() const noexcept { return position_; }

 private:
  std::size_t position_;
};

//! The longest transfer-function text parse_transfer_function accepts [characters]. It exceeds
//! the longest text to_string() writes for an accepted function, so that every printed function
//! parses again: two polynomials of degree 200, each term at most " - " + 23 digits + "*s^200"
//! (201 x 32), plus the delay and parentheses, are at most 12,901 characters.
inline constexpr std::size_t kMaxTransferFunctionLength = 20000;

//! Parses text such as "8/(s^2+0.878*s+21.5)", "(0.069s^2+8.41s+0.91)/(s^4+...)",
//! "(1-0.5*s)/(s+1)^3", "exp(-2*s)/(1+10*s)^2": numbers (scientific too), s, + - * / ^ with
//! integer powers, parentheses, implicit multiplication and one exp(-L*s) delay factor.
//! Throws ParseError (position and what was expected) or std::invalid_argument (improper); also
//! for a text longer than kMaxTransferFunctionLength or nested more than 100 levels deep.
TransferFunction parse_transfer_function(std::string_view text);

}  // namespace uslc
