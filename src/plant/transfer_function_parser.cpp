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

// Guards against accidental huge expansions; equal to kMaxDegree, since to_string() writes a
// polynomial with powers up to its degree and the text must parse again (fuzzing found
// (s^20)^19 printed as s^380; with powers up to 100, a degree of 150 would print unparsable).
constexpr unsigned kMaxPower = 200;
// The parser recurses once per parenthesis, exp( and unary sign: bounded, so that no input can
// overflow the stack; a longer text than any real plant needs is refused before parsing.
constexpr int kMaxDepth = 100;
// Products of powers could otherwise grow polynomials without bound (and O(n^2) time).
constexpr std::size_t kMaxDegree = 200;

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
    if (text_.size() > kMaxTransferFunctionLength) {
      throw ParseError(kMaxTransferFunctionLength, "the text is " + std::to_string(text_.size()) +
                                                       " characters long, more than " +
                                                       std::to_string(kMaxTransferFunctionLength));
    }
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
  //! Counts one level of recursion for the lifetime of the object.
  class Nested {
   public:
    explicit Nested(Parser& p) : p_(p) {
      if (++p_.depth_ > kMaxDepth) {
        throw ParseError(p_.pos_, "nested more than " + std::to_string(kMaxDepth) +
                                      " levels deep (parentheses, exp or signs)");
      }
    }
    ~Nested() { --p_.depth_; }
    Nested(const Nested&) = delete;
    Nested& operator=(const Nested&) = delete;

   private:
    Parser& p_;
  };

  //! r, unless a polynomial of it exceeds kMaxDegree.
  Rational bounded(Rational r) const {
    if (r.num.size() > kMaxDegree + 1 || r.den.size() > kMaxDegree + 1)
      throw ParseError(pos_, "the polynomial degree exceeds " + std::to_string(kMaxDegree));
    return r;
  }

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
        r.num = add(multiply(r.num, t.den), multiply(t.num, r.den), sign);
        r.den = multiply(r.den, t.den);
      }
      r = bounded(std::move(r));
    }
  }

  Rational term() {
    Rational r = unary();
    for (;;) {
      skip_ws();
      const char c = peek();
      if (c == '*') {
        ++pos_;
        r = bounded(multiply(r, unary()));
      } else if (c == '/') {
        ++pos_;
        skip_ws();
        const std::size_t divisor_pos = pos_;
        const Rational d = unary();
        if (is_zero(d.num)) throw ParseError(divisor_pos, "division by zero");
        r = bounded(multiply(r, Rational{d.den, d.num, -d.exponent, d.has_exp}));
      } else if (starts_implicit_factor()) {
        r = bounded(multiply(r, power()));
      } else {
        return r;
      }
    }
  }

  Rational unary() {
    skip_ws();
    if (peek() == '-') {
      const Nested level(*this);
      ++pos_;
      Rational r = unary();
      for (double& c : r.num) c = -c;
      return r;
    }
    if (peek() == '+') {
      const Nested level(*this);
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
    Rational result;
    result.num = {1.0};
    result.has_exp = base.has_exp;
    for (unsigned i = 0; i < n; ++i) result = bounded(multiply(result, base));
    return result;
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
      const Nested level(*this);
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
    const Nested level(*this);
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
  int depth_ = 0;
};

}  // namespace

TransferFunction parse_transfer_function(std::string_view text) { return Parser(text).run(); }

}  // namespace uslc
