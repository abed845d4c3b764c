// Self-checking test of the runtime for cross builds (no GoogleTest there): run under qemu-arm
// for arm-linux-gnueabihf. Built with -fno-exceptions -fno-rtti; Scalar = USLC_RUNTIME_SCALAR
// (float by default). The host GoogleTest suite (tests/test_runtime*.cpp) is the thorough one;
// this checks that the same code computes the same things on the target.
#include <cmath>
#include <cstdio>

#include "g1_loop.hpp"

#ifndef USLC_RUNTIME_SCALAR
#define USLC_RUNTIME_SCALAR float
#endif
using Scalar = USLC_RUNTIME_SCALAR;
using namespace uslc_embedded;

namespace {

int checks = 0, failures = 0;

void check(bool ok, const char* what, double got = 0, double want = 0) {
  ++checks;
  if (!ok) {
    ++failures;
    std::printf("FAIL %s: got %.9g want %.9g\n", what, got, want);
  }
}

// Static storage, as on a microcontroller.
rt::StaticWorkspace<Scalar, kG1Capacity, uslc_policy_data::widest> workspace;
rt::SelfTuningPid<Scalar> loop;

void policy_reference() {
  const rt::PolicyView<Scalar> v = uslc_policy_data::view<Scalar>();
  check(v.valid(), "policy view valid");
  rt::PolicyEvaluation<Scalar> e;
  e.attach(&v, workspace.policy);
  Scalar d[3];
  e.predict(uslc_policy_data::Arrays<Scalar>::reference_input, d);
  const double tol = sizeof(Scalar) == 4 ? 1e-4 * v.max_norm : 1e-12 * v.max_norm;
  for (int k = 0; k < 3; ++k) {
    const double want = uslc_policy_data::Arrays<Scalar>::reference_output[k];
    check(std::fabs(double(d[k]) - want) <= tol, "policy reference output", d[k], want);
  }
}

// y = 1 - exp(-t/tau) at 1 ms: phi_tt = tau ln 20, IAE = tau (1 - exp(-T/tau)), never reaches
// y* (phi_tr NaN), no overshoot; standard rise time (10-90 % of the final sample) within a sample.
void analyzer_first_order() {
  const double tau = 0.1, T = 1.0, h = 1e-3;
  rt::StreamingStepAnalyzer<Scalar> a;
  a.attach(workspace.t, workspace.y, kG1Capacity);
  a.begin(Scalar(1));
  for (int k = 0; k <= 1000; ++k) a.add(Scalar(k * h), Scalar(1 - std::exp(-k * h / tau)));
  a.start_finalize();
  int ticks = 0;
  while (!a.finalize_step(64)) ++ticks;
  check(ticks == 15, "finalize in ceil(1001/64) - 1 calls", ticks, 15);
  rt::WindowIndicators<Scalar> w;
  a.result(w);
  check(std::isnan(w.paper_rise), "phi_tr never reached");
  check(std::fabs(w.paper_settle95 - tau * std::log(20.0)) < 2e-5, "phi_tt = tau ln 20", w.paper_settle95,
        tau * std::log(20.0));
  const double iae = tau * (1 - std::exp(-T / tau));
  check(std::fabs(w.iae - iae) < 1e-5, "IAE", w.iae, iae);
  check(w.overshoot == 0, "no overshoot", w.overshoot, 0);
  const double yf = 1 - std::exp(-T / tau);
  const double rise = tau * std::log((1 - 0.1 * yf) / (1 - 0.9 * yf));
  check(std::fabs(w.rise_time - rise) <= 1.01e-3, "standard rise time within a sample", w.rise_time, rise);
}

void pid_proportional() {
  rt::Pid<Scalar> p;
  rt::PidConfig<Scalar> c;
  c.gains = {Scalar(2), Scalar(0), Scalar(0), Scalar(100)};
  p.configure(c);
  check(p.update(Scalar(1), Scalar(0.25), Scalar(1e-3)) == Scalar(1.5), "P-only output");
}

void closed_loop_g1() {
  const rt::Settings<Scalar> s = g1_settings<Scalar>();
  check(rt::SelfTuningPid<Scalar>::required_capacity(s) <= kG1Capacity, "capacity");
  const rt::SetupError e = loop.setup(s, uslc_policy_data::view<Scalar>(), workspace.view());
  check(e == rt::SetupError::ok, "setup", int(e), 0);
  if (e != rt::SetupError::ok) {
    std::printf("setup: %s\n", rt::to_string(e));
    return;
  }
  G1Plant plant;
  // NaN input holds the output.
  const Scalar u0 = loop.update(Scalar(0), Scalar(0), Scalar(1e-3));
  check(loop.update(Scalar(0), Scalar(NAN), Scalar(1e-3)) == u0, "NaN holds the output");
  loop.start();
  Scalar first_cost = -1;
  long k = 0;
  for (; k < 2000000 && loop.tuning(); ++k) {
    const Scalar u = loop.update(Scalar(0), Scalar(plant.output()), Scalar(1e-3));
    plant.advance(double(u), 1e-3);
    if (first_cost < 0 && loop.counters().cycles == 1) first_cost = loop.last_cost();
  }
  const rt::Counters& c = loop.counters();
  std::printf("G1: status %s after %.0f s, %u cycles, first J %.5g, best J %.5g, gains (%.5g, %.5g, %.5g)\n",
              rt::to_string(loop.status()), k * 1e-3, c.cycles, double(first_cost),
              double(loop.best_cost()), double(loop.best_gains().kp), double(loop.best_gains().ki),
              double(loop.best_gains().kd));
  check(loop.status() == rt::Status::done, "G1 tuning done", int(loop.status()), int(rt::Status::done));
  // J of the initial gains on this experiment (host: 0.5407 with the offline experiment).
  check(std::fabs(first_cost - 0.5407) < 2e-3, "first window J", first_cost, 0.5407);
  check(loop.best_cost() < 0.1, "best J < 0.1", loop.best_cost(), 0.1);
  check(std::isfinite(loop.best_gains().kp) && std::isfinite(loop.best_gains().ki) &&
            std::isfinite(loop.best_gains().kd),
        "finite gains");
  check(c.windows_started == c.windows_completed + c.windows_aborted, "window counters");
  check(loop.commit(), "commit");
  check(loop.committed_gains().kp == loop.best_gains().kp, "committed = best");
}

}  // namespace

int main() {
  policy_reference();
  analyzer_first_order();
  pid_proportional();
  closed_loop_g1();
  std::printf("runtime selftest (%s): %d checks, %d failed\n", sizeof(Scalar) == 4 ? "float" : "double",
              checks, failures);
  return failures == 0 ? 0 : 1;
}
