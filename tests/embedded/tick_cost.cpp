// Per-tick cost of the runtime by phase, for callgrind on the host (docs/RUNTIME.md): G1 at
// 1 kHz tuned to the end, each tick through a non-inlined function named after what the tick
// does, so callgrind's inclusive cost / calls is the mean cost of that kind of tick.
#include <cstdio>

#include "g1_loop.hpp"

#ifndef USLC_RUNTIME_SCALAR
#define USLC_RUNTIME_SCALAR float
#endif
using Scalar = USLC_RUNTIME_SCALAR;
using namespace uslc_embedded;
using Loop = rt::SelfTuningPid<Scalar>;

namespace {
rt::StaticWorkspace<Scalar, kG1Capacity, uslc_policy_data::widest> workspace;
Loop loop;

long counts[6];
// noipa: GCC must neither inline nor fold these identical bodies into one.
#define TICK(name, i)                                     \
  [[gnu::noipa]] Scalar name(Scalar y) {                  \
    ++counts[i];                                          \
    return loop.update(Scalar(0), y, Scalar(1e-3));       \
  }
TICK(tick_plain, 0)      // idle, resting or waiting for calm: PID + filters + calm test
TICK(tick_window, 1)     // a window is open: + excursion checks + one analyzer sample
TICK(tick_finalize, 2)   // + 64 samples of the standard-indicator pass
TICK(tick_evaluate, 3)   // + cost, features, Algorithm 1's decision
TICK(tick_policy, 4)     // + one layer of the policy network (12x64, 64x64 or 64x3)
TICK(tick_propose, 5)    // + de-normalise, limit, next candidate
}  // namespace

int main() {
  if (loop.setup(g1_settings<Scalar>(), uslc_policy_data::view<Scalar>(), workspace.view()) !=
      rt::SetupError::ok)
    return 1;
  G1Plant plant;
  loop.start();
  long ticks = 0;
  while (loop.tuning() && ticks < 2000000) {
    const Scalar y = Scalar(plant.output());
    Scalar u;
    const bool window = loop.status() == rt::Status::exciting || loop.status() == rt::Status::verifying;
    if (window) u = tick_window(y);
    else if (!loop.analysing()) u = tick_plain(y);
    else switch (loop.stage()) {
        case Loop::Stage::finalize: u = tick_finalize(y); break;
        case Loop::Stage::evaluate: u = tick_evaluate(y); break;
        case Loop::Stage::policy: u = tick_policy(y); break;
        default: u = tick_propose(y); break;
      }
    plant.advance(double(u), 1e-3);
    ++ticks;
  }
  std::printf("%ld ticks, status %s, best J %g\n", ticks, rt::to_string(loop.status()),
              double(loop.best_cost()));
  const char* names[6] = {"plain", "window", "finalize", "evaluate", "policy", "propose"};
  for (int i = 0; i < 6; ++i) std::printf("tick_%s: %ld ticks\n", names[i], counts[i]);
  return loop.status() == rt::Status::done ? 0 : 1;
}
