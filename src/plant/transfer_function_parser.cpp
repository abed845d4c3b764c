// Recursive-descent parser for transfer-function text. Every subexpression evaluates to a
// rational function num(s)/den(s) (polynomials with ascending powers here) times an optional
// exp(e*s); sums and products are done by polynomial arithmetic. Common factors are not
// cancelled: (s+1)/(s+1) stays a first-order over first-order function, which keeps the
// arithmetic exact and predictable (only sums over identical denominators are merged).
//
// Grammar (whitespace allowed between tokens):
//   input   := expr END
//   expr    := term (('+' | '-') term)*
//   term    := unary (('*' | '/') unary | power)*        -- juxtaposition: 8.41s, 2(s+1)
//   unary   := ('-' | '+') unary | power
//   power   := primary ('^' digits)?
//   primary := number | 's' | '(' expr ')' | 'exp' '(' expr ')'
// Implicit multiplication has the precedence of '*' (left to right: 1/2s is s/2), and it applies
// only before 's', '(' or 'exp', so "2 3" is an error rather than 6.

#include <algorithm>
#include <charconv>
#include <cmath>
#include <string>

#include "uslc/plant/transfer_function.hpp"

namespace uslc {

namespace {

using Poly = std::vector<double>;  // ascending powers: p[i] multiplies s^i

constexpr unsigned kMaxPower = 100;  // guards against accidental huge expansions
// The same bound on the degree after expansion: (s^100)^100 would take minutes and gigabytes,
// and to_string() writes the result with powers that must parse again.
constexpr std::size_t kMaxDegree = kMaxPower;

void trim(Poly& p) {
  while (p.size() > 1 && p.back() == 0.0) p.pop_back();
  if (p.empty()) p.push_back(0.0);
}

bool is_zero(const Poly& p) {
  return std::all_of(p.begin(), p.end(), [](double c) { return c == 0.0; });
}

Poly multiply(const Poly& a, const Poly& b) {
  Poly r(a.size() + b.size() - 1, 0.0);
  for (std::size_t i = 0; i < a.size(); ++i) {
    if (a[i] == 0.0) continue;
    for (std::size_t j = 0; j < b.size(); ++j) r[i + j] += a[i] * b[j];
  }
  trim(r);
  return r;
}

Poly add(const Poly& a, const Poly& b, double sign) {
  Poly r(std::max(a.size(), b.size()), 0.0);
  for (std::size_t i = 0; i < a.size(); ++i) r[i] += a[i];
  for (std::size_t i = 0; i < b.size(); ++i) r[i] += sign * b[i];
  trim(r);
  return r;
}

//! num/den * exp(exponent*s); has_exp marks that an exp factor is inside.
struct Rational {
  Poly num{0.0};
  Poly den{1.0};
  double exponent = 0.0;
  bool has_exp = false;
};

Rational multiply(const Rational& a, const Rational& b) {
  return {multiply(a.num, b.num), multiply(a.den, b.den), a.exponent + b.exponent,
          a.has_exp || b.has_exp};
}

class Parser {
 public:
  explicit Parser(std::string_view text) : text_(text) {}

  TransferFunction run() {
    skip_ws();
    if (at_end()) throw ParseError(pos_, "empty input: expected a number, 's', '(' or 'exp'");
    Rational r = expr();
    skip_ws();
    if (!at_end()) {
      throw ParseError(pos_, std::string("unexpected '") + text_[pos_] +
                                 "': expected an operator or the end of the input");
    }
    if (r.exponent > 0.0) {
      throw ParseError(exp_pos_,
                       "exp(...) yields a negative delay (e^{+Ls}); only a net exp(-L*s) with "
                       "L >= 0 is allowed");
    }
    Poly num = r.num;
    Poly den = r.den;
    trim(num);
    trim(den);
    // Monic denominator: scale both so that the highest denominator coefficient is 1.
    const double lead = den.back();
    for (double& c : num) c /= lead;
    for (double& c : den) c /= lead;
    std::reverse(num.begin(), num.end());
    std::reverse(den.begin(), den.end());
    const double delay = r.exponent == 0.0 ? 0.0 : -r.exponent;  // avoid -0.0
    return TransferFunction::from_coefficients(std::move(num), std::move(den), delay);
  }

 private:
  bool at_end() const { return pos_ >= text_.size(); }
  char peek() const { return at_end() ? '\0' : text_[pos_]; }
  static bool is_digit(char c) { return c >= '0' && c <= '9'; }

  void skip_ws() {
    while (!at_end() && (text_[pos_] == ' ' || text_[pos_] == '\t' || text_[pos_] == '\n' ||
                         text_[pos_] == '\r')) {
      ++pos_;
    }
  }

  bool at_exp() const { return text_.substr(pos_, 3) == "exp"; }
  bool starts_implicit_factor() const { return peek() == 's' || peek() == '(' || at_exp(); }

  void expect(char c) {
    skip_ws();
    if (peek() != c) throw ParseError(pos_, std::string("expected '") + c + "'");
    ++pos_;
  }

  Rational expr() {
    Rational r = term();
    for (;;) {
      skip_ws();
      const char c = peek();
      if (c != '+' && c != '-') return r;
      const std::size_t op_pos = pos_;
      ++pos_;
      const Rational t = term();
      if (r.has_exp || t.has_exp) {
        throw ParseError(op_pos,
                         "the delay factor exp(-L*s) must multiply the whole transfer function, "
                         "not one term of a sum");
      }
      const double sign = c == '+' ? 1.0 : -1.0;
      if (r.den == t.den) {
        r.num = add(r.num, t.num, sign);
      } else {
        require_degree(r.num.size() + t.den.size(), op_pos);
        require_degree(t.num.size() + r.den.size(), op_pos);
        require_degree(r.den.size() + t.den.size(), op_pos);
        r.num = add(multiply(r.num, t.den), multiply(t.num, r.den), sign);
        r.den = multiply(r.den, t.den);
      }
    }
  }

  Rational term() {
    Rational r = unary();
    for (;;) {
      skip_ws();
      const char c = peek();
      const std::size_t op_pos = pos_;
      if (c == '*') {
        ++pos_;
        r = product(r, unary(), op_pos);
      } else if (c == '/') {
        ++pos_;
        skip_ws();
        const std::size_t divisor_pos = pos_;
        const Rational d = unary();
        if (is_zero(d.num)) throw ParseError(divisor_pos, "division by zero");
        r = product(r, Rational{d.den, d.num, -d.exponent, d.has_exp}, op_pos);
      } else if (starts_implicit_factor()) {
        r = product(r, power(), op_pos);
      } else {
        return r;
      }
    }
  }

  Rational unary() {
    skip_ws();
    if (peek() == '-') {
      ++pos_;
      Rational r = unary();
      for (double& c : r.num) c = -c;
      return r;
    }
    if (peek() == '+') {
      ++pos_;
      return unary();
    }
    return power();
  }

  Rational power() {
    Rational base = primary();
    skip_ws();
    if (peek() != '^') return base;
    ++pos_;
    skip_ws();
    const std::size_t power_pos = pos_;
    if (!is_digit(peek())) throw ParseError(power_pos, "expected a non-negative integer power");
    unsigned n = 0;
    while (is_digit(peek())) {
      n = std::min(n * 10 + static_cast<unsigned>(peek() - '0'), kMaxPower + 1);
      ++pos_;
    }
    const bool exponent_part =
        (peek() == 'e' || peek() == 'E') && !at_exp() &&
        (is_digit(pos_ + 1 < text_.size() ? text_[pos_ + 1] : '\0') ||
         ((pos_ + 1 < text_.size() && (text_[pos_ + 1] == '+' || text_[pos_ + 1] == '-'))));
    if (peek() == '.' || exponent_part) {
      throw ParseError(power_pos, "the power must be a non-negative integer");
    }
    if (n > kMaxPower) {
      throw ParseError(power_pos, "the power exceeds " + std::to_string(kMaxPower));
    }
    const std::size_t degree = std::max(base.num.size(), base.den.size()) - 1;
    if (degree * n > kMaxDegree) throw degree_error(power_pos);
    Rational result;
    result.num = {1.0};
    result.has_exp = base.has_exp;
    for (unsigned i = 0; i < n; ++i) result = multiply(result, base);
    return result;
  }

  //! a * b, refused at `at` if a polynomial of it would exceed kMaxDegree.
  static Rational product(const Rational& a, const Rational& b, std::size_t at) {
    require_degree(a.num.size() + b.num.size(), at);
    require_degree(a.den.size() + b.den.size(), at);
    return multiply(a, b);
  }
  //! The product of polynomials of these coefficient counts, summed, stays within kMaxDegree.
  static void require_degree(std::size_t sizes, std::size_t at) {
    if (sizes - 2 > kMaxDegree) throw degree_error(at);
  }
  static ParseError degree_error(std::size_t at) {
    return ParseError(at, "the expanded polynomial exceeds degree " + std::to_string(kMaxDegree));
  }

  Rational primary() {
    skip_ws();
    const char c = peek();
    if (is_digit(c) || c == '.') return number();
    if (c == 's') {
      ++pos_;
      return Rational{{0.0, 1.0}, {1.0}, 0.0, false};
    }
    if (c == '(') {
      ++pos_;
      Rational r = expr();
      expect(')');
      return r;
    }
    if (at_exp()) return exp_factor();
    throw ParseError(pos_, "expected a number, 's', '(' or 'exp'");
  }

  Rational number() {
    const std::size_t start = pos_;
    std::size_t end = pos_;
    std::size_t digits = 0;
    while (end < text_.size() && is_digit(text_[end])) ++end, ++digits;
    if (end < text_.size() && text_[end] == '.') {
      ++end;
      while (end < text_.size() && is_digit(text_[end])) ++end, ++digits;
    }
    if (digits == 0) throw ParseError(start, "expected a number, 's', '(' or 'exp'");
    // An exponent only if digits follow, so that "2exp(-s)" stays 2*exp(-s).
    if (end < text_.size() && (text_[end] == 'e' || text_[end] == 'E')) {
      std::size_t e = end + 1;
      if (e < text_.size() && (text_[e] == '+' || text_[e] == '-')) ++e;
      if (e < text_.size() && is_digit(text_[e])) {
        while (e < text_.size() && is_digit(text_[e])) ++e;
        end = e;
      }
    }
    double value = 0.0;
    const char* first = text_.data() + start;
    const char* last = text_.data() + end;
    const auto result = std::from_chars(first, last, value);
    if (result.ec != std::errc() || result.ptr != last || !std::isfinite(value)) {
      throw ParseError(start, "number out of range");
    }
    pos_ = end;
    return Rational{{value}, {1.0}, 0.0, false};
  }

  Rational exp_factor() {
    const std::size_t start = pos_;
    if (exp_seen_) throw ParseError(start, "only one exp(-L*s) delay factor is allowed");
    exp_seen_ = true;
    exp_pos_ = start;
    pos_ += 3;
    expect('(');
    skip_ws();
    const std::size_t arg_pos = pos_;
    Rational arg = expr();
    expect(')');
    trim(arg.num);
    trim(arg.den);
    // The argument must be c*s with a constant c: a polynomial of degree <= 1 with no constant
    // term over a constant denominator.
    if (arg.den.size() != 1 || arg.num.size() > 2 || arg.num[0] != 0.0) {
      throw ParseError(arg_pos, "the argument of exp must be -L*s with a constant L >= 0");
    }
    const double coefficient = arg.num.size() == 2 ? arg.num[1] / arg.den[0] : 0.0;
    if (!std::isfinite(coefficient)) throw ParseError(arg_pos, "delay out of range");
    return Rational{{1.0}, {1.0}, coefficient, true};
  }

  std::string_view text_;
  std::size_t pos_ = 0;
  bool exp_seen_ = false;
  std::size_t exp_pos_ = 0;
};

}  // namespace

TransferFunction parse_transfer_function(std::string_view text) { return Parser(text).run(); }

}  // namespace uslc
