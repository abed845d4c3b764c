// Transfer-function parser and TransferFunction: exact coefficients expanded by hand.

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <random>
#include <string>
#include <vector>

#include "uslc/plant/plant.hpp"
#include "uslc/plant/transfer_function.hpp"

namespace {

using uslc::parse_transfer_function;
using uslc::ParseError;
using uslc::TransferFunction;

// Coefficients equal to a relative 1e-12 (hand expansions are exact up to rounding).
void expect_coefficients(const std::vector<double>& actual, const std::vector<double>& expected,
                         const std::string& what) {
  ASSERT_EQ(actual.size(), expected.size()) << what;
  for (std::size_t i = 0; i < expected.size(); ++i) {
    EXPECT_NEAR(actual[i], expected[i], 1e-12 * std::max(1.0, std::fabs(expected[i])))
        << what << " coefficient " << i;
  }
}

void expect_tf(const TransferFunction& tf, const std::vector<double>& num,
               const std::vector<double>& den, double delay = 0.0) {
  expect_coefficients(tf.num, num, "numerator");
  expect_coefficients(tf.den, den, "denominator");
  EXPECT_NEAR(tf.delay, delay, 1e-15);
}

// Position of the ParseError thrown by text, or npos if none (or another exception) was thrown.
std::size_t error_position(const std::string& text) {
  try {
    parse_transfer_function(text);
  } catch (const ParseError& e) {
    return e.position();
  } catch (...) {
  }
  return std::string::npos;
}

TEST(TransferFunctionParser, PaperCaseA) {
  expect_tf(parse_transfer_function("8/(s^2+0.878*s+21.5)"), {8.0}, {1.0, 0.878, 21.5});
}

TEST(TransferFunctionParser, PaperCaseBWithImplicitMultiplication) {
  expect_tf(parse_transfer_function("(0.069s^2+8.41s+0.91)/(s^4+25.14s^3+161.8s^2+16.75s+1.28)"),
            {0.069, 8.41, 0.91}, {1.0, 25.14, 161.8, 16.75, 1.28});
}

TEST(TransferFunctionParser, NegativeConstantTerm) {
  expect_tf(parse_transfer_function("(0.8s^2+9.40s+1.04)/(s^4+25.01s^3+159.8s^2+17.17s-0.46)"),
            {0.8, 9.40, 1.04}, {1.0, 25.01, 159.8, 17.17, -0.46});
}

TEST(TransferFunctionParser, PowerOfSum) {
  // (s+1)^3 = s^3 + 3s^2 + 3s + 1
  expect_tf(parse_transfer_function("(1-0.5*s)/(s+1)^3"), {-0.5, 1.0}, {1.0, 3.0, 3.0, 1.0});
}

TEST(TransferFunctionParser, DelayAndNormalization) {
  // (1+10s)^2 = 100s^2 + 20s + 1 -> monic s^2 + 0.2s + 0.01, numerator 1/100.
  expect_tf(parse_transfer_function("exp(-2*s)/(1+10*s)^2"), {0.01}, {1.0, 0.2, 0.01}, 2.0);
}

TEST(TransferFunctionParser, DelaySpellings) {
  for (const char* text : {"exp(-2s)/(s+1)", "exp(-s*2)/(s+1)", "exp(-2*s)/(s+1)",
                           "1/(s+1)*exp(-2*s)", "exp( - 2 * s )*1/(s+1)", "(exp(-2s))/(s+1)",
                           "1/(s+1)/exp(2*s)", "exp(-4*s/2)/(s+1)", "exp(-2e0*s)/(s+1)"}) {
    SCOPED_TRACE(text);
    expect_tf(parse_transfer_function(text), {1.0}, {1.0, 1.0}, 2.0);
  }
  expect_tf(parse_transfer_function("exp(-0.5*s)/(s+1)"), {1.0}, {1.0, 1.0}, 0.5);
  expect_tf(parse_transfer_function("2exp(-s)/(s+1)"), {2.0}, {1.0, 1.0}, 1.0);
  expect_tf(parse_transfer_function("exp(-0*s)/(s+1)"), {1.0}, {1.0, 1.0}, 0.0);
}

TEST(TransferFunctionParser, SumOfFractions) {
  // 100/(s+10)^2 * (1/(s+1) + 0.5/(s+0.05))
  // inner sum = ((s+0.05) + 0.5(s+1)) / ((s+1)(s+0.05)) = (1.5s + 0.55)/(s^2 + 1.05s + 0.05)
  // total     = (150s + 55) / ((s^2 + 20s + 100)(s^2 + 1.05s + 0.05))
  //           = (150s + 55) / (s^4 + 21.05s^3 + 121.05s^2 + 106s + 5)
  expect_tf(parse_transfer_function("100/(s+10)^2*(1/(s+1)+0.5/(s+0.05))"), {150.0, 55.0},
            {1.0, 21.05, 121.05, 106.0, 5.0});
}

TEST(TransferFunctionParser, ProductDenominatorWithIntegrator) {
  // (s+6)^2 = s^2 + 12s + 36; s(s+1)^2(s+36) = s(s^2+2s+1)(s+36) = s^4 + 38s^3 + 73s^2 + 36s
  expect_tf(parse_transfer_function("(s+6)^2/(s*(s+1)^2*(s+36))"), {1.0, 12.0, 36.0},
            {1.0, 38.0, 73.0, 36.0, 0.0});
}

TEST(TransferFunctionParser, NumbersAndImplicitMultiplication) {
  expect_tf(parse_transfer_function("1e-3/(2.5E+2*s+1)"), {1e-3 / 250.0}, {1.0, 1.0 / 250.0});
  expect_tf(parse_transfer_function("2(s+1)/((s+2)(s+3))"), {2.0, 2.0}, {1.0, 5.0, 6.0});
  expect_tf(parse_transfer_function("8.41s/(s^2+.5s+1.)"), {8.41, 0.0}, {1.0, 0.5, 1.0});
  expect_tf(parse_transfer_function("  -3 / ( s + 1 ) "), {-3.0}, {1.0, 1.0});
  expect_tf(parse_transfer_function("-s^2/(s^2+1)"), {-1.0, 0.0, 0.0}, {1.0, 0.0, 1.0});
  expect_tf(parse_transfer_function("1/(--s+1)"), {1.0}, {1.0, 1.0});
  expect_tf(parse_transfer_function("1/(s^0+s)"), {1.0}, {1.0, 1.0});
  expect_tf(parse_transfer_function("4"), {4.0}, {1.0});
  expect_tf(parse_transfer_function("(s+1)/(s+1)"), {1.0, 1.0}, {1.0, 1.0});  // not cancelled
  // Identical denominators are merged, not multiplied: 1/(s+1) + 1/(s+1) = 2/(s+1).
  expect_tf(parse_transfer_function("1/(s+1)+1/(s+1)"), {2.0}, {1.0, 1.0});
  // Implicit multiplication has the precedence of '*': 1/2s = s/2.
  expect_tf(parse_transfer_function("1/2s/(s+1)"), {0.5, 0.0}, {1.0, 1.0});
}

TEST(TransferFunctionParser, ReportsPositions) {
  EXPECT_EQ(error_position("8/(s^2+1"), 8u);
  try {
    parse_transfer_function("8/(s^2+1");
    FAIL() << "no error";
  } catch (const ParseError& e) {
    EXPECT_NE(std::string(e.what()).find("at position 8"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("expected ')'"), std::string::npos) << e.what();
  }
  EXPECT_EQ(error_position("8/(s^2.5+1)"), 5u);
  EXPECT_EQ(error_position(""), 0u);
  EXPECT_EQ(error_position("   "), 3u);
  EXPECT_EQ(error_position("8/(s+1))"), 7u);
  EXPECT_EQ(error_position("8/(s+1) x"), 8u);
  EXPECT_EQ(error_position("8/(s+*1)"), 5u);
  EXPECT_EQ(error_position("8/(s^-1+1)"), 5u);
  EXPECT_EQ(error_position("8/(s^x)"), 5u);
  EXPECT_EQ(error_position("exp(2*s)/(s+1)"), 0u);         // e^{+2s}: a negative delay
  EXPECT_EQ(error_position("1/(s+1)/exp(-2*s)"), 8u);      // the same, from the denominator
  EXPECT_EQ(error_position("exp(-s)*exp(-s)/(s+1)"), 8u);  // two exp factors
  EXPECT_EQ(error_position("exp(exp(-s))"), 4u);
  EXPECT_EQ(error_position("exp(-s^2)/(s+1)"), 4u);  // not linear in s
  EXPECT_EQ(error_position("exp(-s-1)/(s+1)"), 4u);  // constant term
  EXPECT_EQ(error_position("exp(-1/s)/(s+1)"), 4u);
  EXPECT_EQ(error_position("exp -s"), 4u);
  EXPECT_EQ(error_position("1/(s+1)+exp(-s)"), 7u);  // delay on one term of a sum
  EXPECT_EQ(error_position("1/(s-s)"), 2u);          // division by the zero polynomial
  EXPECT_EQ(error_position("1/0"), 2u);
  EXPECT_EQ(error_position("1/(s+1e999)"), 5u);
  EXPECT_EQ(error_position("2 3"), 2u);
  EXPECT_EQ(error_position("1/(s+1)^201"), 8u);
  // The degree after expansion is bounded like a power (found by fuzzing: (s^20)^19 parsed to
  // s^380, which to_string() wrote as text the parser refuses; ((s^100)^100)^100 never ended).
  EXPECT_NE(error_position("8/(s^20)^19"), std::string::npos);
  EXPECT_NE(error_position("((s^100)^100)^100"), std::string::npos);
  EXPECT_NE(error_position("1/((s+1)^110*(s+2)^110)"), std::string::npos);
  EXPECT_NE(error_position("1/(s^110+1/(s^110+1))"), std::string::npos);
  EXPECT_EQ(error_position("1/(s+1)^200"), std::string::npos);
  // At the bound the text round-trips: the powers to_string() writes parse again.
  const std::string printed = parse_transfer_function("1/((s+1)^100*(s^100+2))").to_string();
  EXPECT_EQ(parse_transfer_function(printed).to_string(), printed);
  try {
    parse_transfer_function("(s+1");
    FAIL() << "no error";
  } catch (const ParseError& e) {
    EXPECT_EQ(e.position(), 4u);
  }
  try {
    parse_transfer_function("1/(s+)");
    FAIL() << "no error";
  } catch (const ParseError& e) {
    EXPECT_EQ(e.position(), 5u);
    EXPECT_NE(std::string(e.what()).find("expected a number, 's', '(' or 'exp'"), std::string::npos)
        << e.what();
  }
}

TEST(TransferFunctionParser, RejectsImproper) {
  try {
    parse_transfer_function("s^2/(s+1)");
    FAIL() << "no error";
  } catch (const ParseError&) {
    FAIL() << "improper is a semantic error, not a ParseError";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("improper transfer function: numerator degree 2 > "
                                         "denominator degree 1"),
              std::string::npos)
        << e.what();
  }
  EXPECT_THROW(parse_transfer_function("s"), std::invalid_argument);
}

TEST(TransferFunctionParser, RoundTripThroughToString) {
  for (const char* text :
       {"8/(s^2+0.878*s+21.5)", "(0.069s^2+8.41s+0.91)/(s^4+25.14s^3+161.8s^2+16.75s+1.28)",
        "(1-0.5*s)/(s+1)^3", "exp(-2*s)/(1+10*s)^2", "100/(s+10)^2*(1/(s+1)+0.5/(s+0.05))",
        "(s+6)^2/(s*(s+1)^2*(s+36))", "exp(-0.1*s)*(-3s+1e-7)/(3s^2+1e5)", "0/(s+1)", "4",
        "(s^2-2s+1)/(s^2+s+1)"}) {
    SCOPED_TRACE(text);
    const TransferFunction tf = parse_transfer_function(text);
    const std::string printed = tf.to_string();
    SCOPED_TRACE(printed);
    const TransferFunction back = parse_transfer_function(printed);
    expect_tf(back, tf.num, tf.den, tf.delay);
  }
}

// Found by fuzzing: "-0." printed as "(-0)/(1)", which parses to +0 and prints as "(0)/(1)".
TEST(TransferFunctionParser, NegativeZeroPrintsAsZero) {
  EXPECT_EQ(parse_transfer_function("-0.").to_string(), "(0)/(1)");
  EXPECT_EQ(parse_transfer_function("(-0*s - 1)/(s+1)").to_string(), "(-1)/(1*s + 1)");
}

TEST(TransferFunctionParser, RandomRoundTrip) {
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> coefficient(-1e3, 1e3);
  std::uniform_int_distribution<int> degree(0, 6);
  for (int trial = 0; trial < 200; ++trial) {
    const int n = degree(rng);
    std::vector<double> den{1.0};
    for (int i = 0; i < n; ++i) den.push_back(coefficient(rng) * std::pow(10.0, i % 3 - 1));
    std::vector<double> num;
    const int m = std::uniform_int_distribution<int>(0, n)(rng);
    for (int i = 0; i <= m; ++i) num.push_back(coefficient(rng));
    if (num[0] == 0.0) num[0] = 1.0;
    const double delay = trial % 2 ? coefficient(rng) * coefficient(rng) * 1e-6 + 1.0 : 0.0;
    const TransferFunction tf = TransferFunction::from_coefficients(num, den, std::fabs(delay));
    const TransferFunction back = parse_transfer_function(tf.to_string());
    expect_tf(back, tf.num, tf.den, tf.delay);
  }
}

TEST(TransferFunction, FromCoefficientsValidates) {
  const TransferFunction tf = TransferFunction::from_coefficients({0.0, 0.0, 2.0}, {0.0, 1.0, 3.0});
  EXPECT_EQ(tf.num, std::vector<double>{2.0});
  EXPECT_EQ(tf.den, (std::vector<double>{1.0, 3.0}));
  EXPECT_EQ(tf.order(), 1);
  EXPECT_TRUE(tf.strictly_proper());
  const double nan = std::numeric_limits<double>::quiet_NaN();
  EXPECT_THROW(TransferFunction::from_coefficients({1.0}, {0.0, 0.0}), std::invalid_argument);
  EXPECT_THROW(TransferFunction::from_coefficients({1.0}, {}), std::invalid_argument);
  EXPECT_THROW(TransferFunction::from_coefficients({}, {1.0}), std::invalid_argument);
  EXPECT_THROW(TransferFunction::from_coefficients({nan}, {1.0}), std::invalid_argument);
  EXPECT_THROW(TransferFunction::from_coefficients({1.0}, {1.0, nan}), std::invalid_argument);
  EXPECT_THROW(TransferFunction::from_coefficients({1.0}, {1.0, 1.0}, -1.0), std::invalid_argument);
  EXPECT_THROW(TransferFunction::from_coefficients({1.0}, {1.0, 1.0}, nan), std::invalid_argument);
  EXPECT_THROW(TransferFunction::from_coefficients({1.0, 0.0, 0.0}, {1.0, 1.0}),
               std::invalid_argument);
  // Not normalized: raw coefficients are kept.
  const TransferFunction raw = TransferFunction::from_coefficients({2.0}, {4.0, 2.0});
  EXPECT_EQ(raw.den, (std::vector<double>{4.0, 2.0}));
  const TransferFunction biproper = TransferFunction::from_coefficients({1.0, 2.0}, {1.0, 3.0});
  EXPECT_FALSE(biproper.strictly_proper());
}

TEST(TransferFunction, DcGain) {
  EXPECT_DOUBLE_EQ(parse_transfer_function("8/(s^2+0.878*s+21.5)").dc_gain(), 8.0 / 21.5);
  EXPECT_EQ(parse_transfer_function("1/(s*(s+1))").dc_gain(),
            std::numeric_limits<double>::infinity());
  EXPECT_EQ(parse_transfer_function("-1/(s*(s+1))").dc_gain(),
            -std::numeric_limits<double>::infinity());
  EXPECT_EQ(parse_transfer_function("1/(s^2*(s-1))").dc_gain(),
            -std::numeric_limits<double>::infinity());
  EXPECT_TRUE(std::isnan(parse_transfer_function("s/(s*(s+1))").dc_gain()));
  EXPECT_DOUBLE_EQ(parse_transfer_function("exp(-3s)*2/(s+4)").dc_gain(), 0.5);
}

TEST(Plant, WrapsTransferFunction) {
  const uslc::Plant plant(parse_transfer_function("exp(-0.5s)*8/(s^2+0.878*s+21.5)"));
  EXPECT_TRUE(plant.is_lti());
  EXPECT_EQ(plant.lti().states(), 2);
  EXPECT_DOUBLE_EQ(plant.delay(), 0.5);
  ASSERT_TRUE(plant.dc_gain().has_value());
  EXPECT_DOUBLE_EQ(*plant.dc_gain(), 8.0 / 21.5);
  ASSERT_TRUE(plant.transfer_function().has_value());
  EXPECT_EQ(plant.describe(), plant.transfer_function()->to_string());
  EXPECT_THROW(plant.make_nonlinear(), std::logic_error);
}

// --- inputs from outside: bounded recursion, length and degree; zero plants -------------------

//! The message of the ParseError parse_transfer_function(text) must throw.
std::string parse_error_of(const std::string& text) {
  try {
    parse_transfer_function(text);
  } catch (const ParseError& e) {
    return e.what();
  }
  ADD_FAILURE() << "no ParseError for a text of " << text.size() << " characters";
  return "";
}

TEST(TransferFunctionParser, DeepNestingIsRefusedNotAStackOverflow) {
  // 4,000 levels: under the 10,000-character limit, so the depth limit is what refuses it.
  const std::string deep = std::string(4000, '(') + "1" + std::string(4000, ')');
  EXPECT_NE(parse_error_of(deep).find("nested more than 100 levels"), std::string::npos);
  const std::string signs = std::string(5000, '-') + "1/(s+1)";
  EXPECT_NE(parse_error_of(signs).find("nested more than 100 levels"), std::string::npos);
  std::string exps;
  for (int i = 0; i < 2000; ++i) exps += "exp(";
  // Refused at the second exp( (one delay factor only), before any depth is reached.
  EXPECT_NE(parse_error_of(exps).find("only one exp(-L*s)"), std::string::npos);
  // 60 levels of parentheses are fine.
  const TransferFunction ok =
      parse_transfer_function(std::string(60, '(') + "1/(s+1)" + std::string(60, ')'));
  EXPECT_EQ(ok.den, (std::vector<double>{1.0, 1.0}));
}

TEST(TransferFunctionParser, LongTextAndHugeDegreeAreRefused) {
  const std::string long_text = "1/(s+1)" + std::string(20000, ' ');
  EXPECT_NE(parse_error_of(long_text).find("20007 characters long, more than 20000"),
            std::string::npos);
  std::string powers = "1/(";
  for (int i = 0; i < 10; ++i) powers += "(s+1)^100*";
  powers += "(s+1))";
  EXPECT_NE(parse_error_of(powers).find("degree exceeds 200"), std::string::npos);
  EXPECT_NE(parse_error_of("1/((s+1)^100)^100").find("degree exceeds 200"), std::string::npos);
  // Degree 200 itself, and a text at the limit, are accepted.
  EXPECT_EQ(parse_transfer_function("1/((s+1)^100*(s+2)^100)").order(), 200);
  const std::string at_limit = "1/(s+1)" + std::string(20000 - 7, ' ');
  EXPECT_EQ(parse_transfer_function(at_limit).order(), 1);
}

// Fuzzing found 8/(s+10)^191 printed longer than the old 10,000-character limit. The longest
// printed text (degree 200 twice, every coefficient of the widest form, a delay) parses again.
TEST(TransferFunctionParser, TheLongestPrintedFunctionParsesBack) {
  const std::vector<double> widest(201, -1.2345678901234567e-300);
  std::vector<double> monic = widest;  // parsing scales the denominator to lead with 1
  monic[0] = 1.0;
  const auto tf = TransferFunction::from_coefficients(widest, monic, 1.2345678901234567e-300);
  const std::string printed = tf.to_string();
  EXPECT_GT(printed.size(), 12600u);
  EXPECT_LE(printed.size(), 12901u);
  EXPECT_EQ(parse_transfer_function(printed).to_string(), printed);
}

TEST(Plant, ZeroTransferFunctionIsRefused) {
  for (const char* text : {"0", "0*s", "s-s", "0/(s+1)", "(s-s)/(s^2+1)", "0*exp(-s)/(s+1)"}) {
    try {
      const uslc::Plant plant(parse_transfer_function(text));
      ADD_FAILURE() << text << " was accepted";
    } catch (const std::invalid_argument& e) {
      EXPECT_NE(std::string(e.what()).find("is zero"), std::string::npos)
          << text << ": " << e.what();
    }
  }
  // A static gain and a plant whose DC gain alone is 0 are not zero plants.
  EXPECT_EQ(uslc::Plant(parse_transfer_function("2")).lti().states(), 0);
  EXPECT_EQ(*uslc::Plant(parse_transfer_function("s/(s+1)^2")).dc_gain(), 0.0);
}

TEST(Plant, ZeroStateSpaceIsRefused) {
  uslc::StateSpace ss;
  ss.a = Eigen::MatrixXd::Identity(2, 2) * -1.0;
  ss.b = Eigen::MatrixXd::Zero(2, 1);
  ss.b(0, 0) = 1.0;
  ss.c = Eigen::MatrixXd::Zero(1, 2);
  ss.c(0, 1) = 1.0;  // reads a state the input never reaches: G(s) = 0
  ss.d = Eigen::MatrixXd::Zero(1, 1);
  EXPECT_THROW(uslc::Plant{ss}, std::invalid_argument);
  ss.a(1, 0) = 1.0;  // now it does: G(s) = 1/(s+1)^2
  EXPECT_NO_THROW(uslc::Plant{ss});
}

}  // namespace
