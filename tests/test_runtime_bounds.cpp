// The runtime's bounds of learning are the tuner's safety constraints (issue 18): the same
// defaults (safety/experiment_bounds.hpp), a crossing only over bound_persistence ticks, every
// candidate that crosses a bound aborted and never accepted, the first window's crossing a
// failure with the committed gains kept, and the tuner's [safety] carried over.

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <string>

#include "runtime/loop.hpp"
#include "uslc/methods/case_runner.hpp"
#include "uslc/policy/policy.hpp"
#include "uslc/runtime/host.hpp"
#include "uslc/safety/experiment_bounds.hpp"
#include "uslc/tuning/case_file.hpp"
#include "uslc/tuning/runtime_learning.hpp"
#include "uslc/tuning/safety.hpp"

namespace {

using namespace uslc;
namespace rt = uslc::runtime;

constexpr double kDt = 1e-3;
constexpr double kInf = std::numeric_limits<double>::infinity();

const Policy& shipped_policy() {
  static const Policy p = Policy::load(std::string(USLC_SOURCE_DIR) + "/models/uslc-policy.json");
  return p;
}

struct Case {
  TuningCase tc;
  Plant plant = make_plant(tc);
  PidSettings controller = make_controller(tc);
  TunerSettings tuner = make_tuner_settings(tc);
  explicit Case(const std::string& file) : tc(test::load_repo_case(file)) {}
  rt::Settings<double> settings() const {
    rt::Settings<double> s;
    s.pid = rt::pid_config<double>(controller);
    s.sample_time = kDt;
    s.amplitude = tc.experiment.amplitude;
    s.window = tc.experiment.duration - tc.experiment.t0;
    s.learning = rt::learning<double>(tuner);
    s.safety = rt::safety<double>(tuner.safety);
    return s;
  }
};

TEST(ExperimentBounds, DefaultsAndPersistence) {
  EXPECT_EQ(default_max_overshoot(0.1), kDefaultMaxOvershoot);
  EXPECT_EQ(default_max_overshoot(0.45), 0.45);
  EXPECT_EQ(default_max_overshoot(std::nan("")), kDefaultMaxOvershoot);
  EXPECT_EQ(default_max_abs_u(-4.0, 3.0, 100.0), 4.0);  // finite limits: u cannot pass them
  EXPECT_EQ(default_max_abs_u(-kInf, 3.0, 2.5), kDefaultEffortFactor * 2.5);
  EXPECT_EQ(default_max_abs_u(-kInf, kInf, 0.0), kInf);
  EXPECT_EQ(default_max_abs_u(-kInf, kInf, kInf), kInf);
  EXPECT_TRUE(outside_bounds(std::nan(""), 0.0, -1.0, 1.0, 1.0));
  EXPECT_TRUE(outside_bounds(0.0, 1.5, -1.0, 1.0, 1.0));
  EXPECT_FALSE(outside_bounds(1.0, -1.0, -1.0, 1.0, 1.0));
  PersistentCrossing c;
  EXPECT_FALSE(c.add(true, 3));
  EXPECT_FALSE(c.add(true, 3));
  EXPECT_FALSE(c.add(false, 3));  // a gap starts the count again
  EXPECT_FALSE(c.add(true, 3));
  EXPECT_FALSE(c.add(true, 3));
  EXPECT_TRUE(c.add(true, 3));
  EXPECT_EQ(c.run(), 3);
}

TEST(RuntimeBounds, CarryTheTunersConstraints) {
  SafetyConstraints c;
  c.max_overshoot = 0.12, c.y_min = -0.5, c.y_max = 2.0, c.max_abs_u = 40.0, c.persistence = 7;
  const rt::Safety<float> f = rt::safety<float>(c);
  EXPECT_FLOAT_EQ(f.max_overshoot, 0.12f);
  EXPECT_FLOAT_EQ(f.y_min, -0.5f);
  EXPECT_FLOAT_EQ(f.y_max, 2.0f);
  EXPECT_FLOAT_EQ(f.max_abs_u, 40.0f);
  EXPECT_EQ(f.bound_persistence, 7);
  EXPECT_EQ(f.abort_error, rt::Safety<float>{}.abort_error);  // the emergency limits kept
  c.y_min = 3.0;
  EXPECT_THROW(rt::safety<double>(c), std::invalid_argument);
  // The runtime refuses what the tuner refuses.
  Case g1("g1-paper.toml");
  for (auto bad : {+[](rt::Settings<double>& s) { s.safety.y_min = s.safety.y_max = 1.0; },
                   +[](rt::Settings<double>& s) { s.safety.max_abs_u = -1.0; },
                   +[](rt::Settings<double>& s) { s.safety.max_overshoot = std::nan(""); },
                   +[](rt::Settings<double>& s) { s.safety.bound_persistence = 0; }}) {
    rt::Settings<double> s = g1.settings();
    bad(s);
    try {
      rt::HostSelfTuningPid<double> loop(s, shipped_policy());
      ADD_FAILURE() << "accepted bad safety settings";
    } catch (const std::invalid_argument& e) {
      EXPECT_NE(std::string(e.what()).find("safety"), std::string::npos) << e.what();
    }
  }
}

//! Runs G2A (its learning crosses the default |u| bound). Per window: the longest run of ticks
//! past the bound. An accepted window never had bound_persistence of them in a row (a derivative
//! kick of a tick or two may pass, as in the tuner's check); each abort came on such a run.
TEST(RuntimeBounds, EveryCandidateThatCrossesABoundIsAbortedAndNeverAccepted) {
  Case g2a("g2a.toml");
  rt::HostSelfTuningPid<double> loop(g2a.settings(), shipped_policy());
  const int persistence = rt::Safety<double>{}.bound_persistence;
  test::TickingPlant plant(g2a.plant, kDt);
  ASSERT_TRUE(loop.start());
  double window_peak = 0.0, bound = kInf, over_bound = kInf;
  int past = 0, longest_past = 0, effort_aborts = 0, accepted = 0;
  unsigned aborts_seen = 0;
  const long max_ticks = static_cast<long>(4000.0 / kDt);
  for (long k = 0; k < max_ticks && loop.tuning(); ++k) {
    const bool in_window = loop.status() == rt::Status::exciting;
    const double u = loop.update(0.0, plant.output(), kDt);
    plant.advance(u);
    if (loop.last_event() == rt::Event::window_started) window_peak = 0.0, past = longest_past = 0;
    if (in_window) {
      window_peak = std::max(window_peak, std::abs(u));
      past = std::abs(u) > bound ? past + 1 : 0;
      longest_past = std::max(longest_past, past);
    }
    if (const unsigned n = loop.counters().aborts[int(rt::AbortReason::effort_bound)]; n > aborts_seen) {
      aborts_seen = n, ++effort_aborts;
      EXPECT_EQ(past, persistence) << "abort " << effort_aborts;  // on the run's last tick
    }
    if (loop.last_event() != rt::Event::candidate_accepted) continue;
    if (++accepted == 1) {  // the defaults come from the first window
      bound = kDefaultEffortFactor * window_peak;
      over_bound = std::max(loop.last_indicators().overshoot / 100, kDefaultMaxOvershoot);
      EXPECT_DOUBLE_EQ(loop.effort_bound(), bound);
      EXPECT_DOUBLE_EQ(loop.overshoot_bound(), over_bound);
    } else {
      EXPECT_LT(longest_past, persistence) << "accepted window " << accepted;
      EXPECT_LE(loop.last_indicators().overshoot / 100, over_bound) << "accepted window " << accepted;
    }
  }
  EXPECT_GT(accepted, 1);
  EXPECT_GT(effort_aborts, 0);  // else the test saw no bound crossed
  EXPECT_EQ(loop.status(), rt::Status::done);  // bounds of learning do not count to max_aborts
}

TEST(RuntimeBounds, AFirstWindowPastAnOutputBoundFailsWithTheCommittedGains) {
  Case g1("g1-paper.toml");
  rt::Settings<double> s = g1.settings();
  s.safety.y_max = 0.9;  // the initial loop rises to 1 and beyond
  rt::HostSelfTuningPid<double> loop(s, shipped_policy());
  test::TickingPlant plant(g1.plant, kDt);
  ASSERT_TRUE(loop.start());
  double y_at_abort = std::nan("");
  for (long k = 0; k < static_cast<long>(100.0 / kDt) && loop.tuning(); ++k) {
    plant.advance(loop.update(0.0, plant.output(), kDt));
    if (loop.last_event() == rt::Event::window_aborted) y_at_abort = plant.output();
  }
  EXPECT_EQ(loop.status(), rt::Status::failed);
  EXPECT_EQ(loop.failure(), rt::Failure::initial_unsafe);
  EXPECT_EQ(loop.last_abort(), rt::AbortReason::output_bound);
  EXPECT_EQ(loop.counters().aborts[int(rt::AbortReason::output_bound)], 1u);
  EXPECT_GT(y_at_abort, 0.85);  // stopped near the bound, not at the window's end
  EXPECT_EQ(loop.gains().kp, loop.committed_gains().kp);
}

}  // namespace
