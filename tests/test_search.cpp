// The rules the tuner and the runtime share (include/uslc/search/): the probe rule and the log
// box, each pinned on its own, and neither allocates (the runtime runs them per tick).
#include <gtest/gtest.h>

#include <cmath>
#include <utility>
#include <vector>

#include "support/alloc_counter.hpp"
#include "uslc/search/log_box.hpp"
#include "uslc/search/probe_rule.hpp"

namespace uslc {
namespace {

// (gain, up) of the current probe: 0 Kp, 1 Ki, 2 Kd.
std::pair<int, bool> probe_of(const ProbeRule<double>& rule) {
  return {rule.gain(), rule.log_factor() > 0.0};
}

TEST(ProbeRule, HalvesAfterFiveFailuresInARow) {
  static_assert(ProbeRule<double>::kFailuresToHalve == 5);
  ProbeRule<double> rule(0.5);
  for (int i = 1; i < ProbeRule<double>::kFailuresToHalve; ++i) {
    rule.failed();
    EXPECT_EQ(rule.scale(), 0.5) << i;
  }
  rule.failed();
  EXPECT_EQ(rule.scale(), 0.25);
  for (int i = 0; i < ProbeRule<double>::kFailuresToHalve; ++i) rule.failed();
  EXPECT_EQ(rule.scale(), 0.125);
}

TEST(ProbeRule, OrderAndTheSkippedReverse) {
  ProbeRule<double> rule(0.5);
  EXPECT_EQ(probe_of(rule), std::make_pair(0, true));  // Kp up first
  EXPECT_EQ(rule.log_factor(), 0.5);
  // With no failure yet the reverse of the last good probe (Kp up, as at the start) is skipped.
  rule.failed();
  EXPECT_EQ(probe_of(rule), std::make_pair(1, true));  // Ki up
  rule.failed();
  EXPECT_EQ(probe_of(rule), std::make_pair(1, false));  // Ki down
  EXPECT_EQ(rule.log_factor(), -0.5);
  rule.failed();
  EXPECT_EQ(probe_of(rule), std::make_pair(2, true));  // Kd up
  // Kd up improves: it comes first again, and its reverse (Kd down) is skipped next.
  rule.improved();
  EXPECT_EQ(probe_of(rule), std::make_pair(2, true));
  rule.failed();
  EXPECT_EQ(probe_of(rule), std::make_pair(0, true));
  // The next failure is no longer right after the improvement: nothing is skipped.
  rule.failed();
  EXPECT_EQ(probe_of(rule), std::make_pair(0, false));
  // Resuming after a pause starts from the probe that last improved.
  rule.resume();
  EXPECT_EQ(probe_of(rule), std::make_pair(2, true));
}

TEST(ProbeRule, AnImprovementResetsTheFailures) {
  ProbeRule<double> rule(0.5);
  for (int i = 0; i < 4; ++i) rule.failed();
  rule.improved();
  for (int i = 0; i < 4; ++i) rule.failed();
  EXPECT_EQ(rule.scale(), 0.5);  // eight failures, but never five in a row
  rule.failed();
  EXPECT_EQ(rule.scale(), 0.25);
}

TEST(ProbeRule, GrowsUpToItsCap) {
  ProbeRule<double> rule(0.2);
  rule.grow(1.5, 0.4);
  EXPECT_DOUBLE_EQ(rule.scale(), 0.3);
  rule.grow(1.5, 0.4);
  EXPECT_EQ(rule.scale(), 0.4);
}

TEST(LogBox, TwoDecadesEachWayInsideTheBounds) {
  const double x0 = std::log(10.0), two = std::log(100.0);
  const LogInterval<double> free = log_box(x0, 0.0, 1e9);
  EXPECT_EQ(free.lo, x0 - two);
  EXPECT_EQ(free.hi, x0 + two);
  const LogInterval<double> cut = log_box(x0, 5.0, 20.0);
  EXPECT_EQ(cut.lo, std::log(5.0));
  EXPECT_EQ(cut.hi, std::log(20.0));
  const LogInterval<double> narrow = log_box(x0, 0.0, 1e9, 0.5);
  EXPECT_EQ(narrow.lo, x0 - 0.5);
  EXPECT_EQ(narrow.hi, x0 + 0.5);
}

TEST(LogBox, OutsideTheBoundsOnlyTheHoldingBoxHoldsTheStart) {
  const double x0 = std::log(1000.0);  // above the upper bound 100
  const LogInterval<double> box = log_box(x0, 1.0, 100.0);
  EXPECT_EQ(box.hi, std::log(100.0));
  EXPECT_LT(box.hi, x0);
  const LogInterval<double> holding = log_box_holding(x0, 1.0, 100.0);
  EXPECT_EQ(holding.lo, x0 - std::log(100.0));  // two decades down, above the lower bound
  EXPECT_EQ(holding.hi, x0);
  // An empty cut: the bounds two decades and more below the start.
  const LogInterval<double> empty = log_box(std::log(1e6), 1.0, 100.0);
  EXPECT_GT(empty.lo, empty.hi);
}

TEST(LogBox, FloatAsTheRuntimeRunsIt) {
  const LogInterval<float> box = log_box_holding(std::log(10.0f), 0.0f, 50.0f);
  EXPECT_EQ(box.lo, std::log(10.0f) - std::log(100.0f));
  EXPECT_EQ(box.hi, std::log(50.0f));
}

TEST(Search, NeitherAllocates) {
  ProbeRule<float> rule(0.5f);
  float sum = 0.0f;
  test::AllocationCounter counter;
  for (int i = 0; i < 100; ++i) {
    if (i % 7 == 0)
      rule.improved(), rule.grow(1.5f, 0.5f);
    else
      rule.failed();
    if (i % 11 == 0) rule.resume();
    sum += rule.log_factor() + static_cast<float>(rule.gain());
    const LogInterval<float> box = log_box_holding(static_cast<float>(i) * 0.1f, 0.5f, 20.0f);
    sum += box.lo + box.hi;
  }
  EXPECT_EQ(counter.count(), 0u);
  EXPECT_TRUE(std::isfinite(sum));
}

}  // namespace
}  // namespace uslc
