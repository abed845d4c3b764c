// A minimal control loop with the runtime's self-tuning PID (docs/RUNTIME.md): a simulated LTI
// plant ticked at 1 kHz (exact ZOH discretisation), regulated at setpoint 0 while
// SelfTuningPid learns its gains with step excitations; it prints each status change and, when
// the session is done, commits and prints the committed gains.
//
//   uslc_runtime_loop [CASE.toml] [POLICY.json] [--max-seconds S] [--noise FRACTION [--noise-seed N]]
//
// CASE defaults to cases/g1-paper.toml (plant, initial gains, target, weights), POLICY to
// models/uslc-policy.json. Exit status 0: learned, verified and committed; 1: the session
// failed or did not finish in S simulated seconds (default 3000), the committed gains kept; 2:
// bad arguments or files. --noise adds Gaussian measurement noise of that std (a fraction of
// the step amplitude) to every sensor read.

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <exception>
#include <random>
#include <string>

#include "uslc/plant/state_space.hpp"
#include "uslc/runtime/host.hpp"
#include "uslc/tuning/runtime_learning.hpp"
#include "uslc/tuning/case_file.hpp"
#include "uslc/methods/case_runner.hpp"

namespace rt = uslc::runtime;

int main(int argc, char** argv) {
  std::string case_path = std::string(USLC_SOURCE_DIR) + "/cases/g1-paper.toml";
  std::string policy_path = std::string(USLC_SOURCE_DIR) + "/models/uslc-policy.json";
  double max_seconds = 3000.0, noise = 0.0;
  unsigned long noise_seed = 0;
  int positional = 0;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--max-seconds" && i + 1 < argc) {
      max_seconds = std::atof(argv[++i]);
    } else if (a == "--noise" && i + 1 < argc) {
      noise = std::atof(argv[++i]);
    } else if (a == "--noise-seed" && i + 1 < argc) {
      noise_seed = std::strtoul(argv[++i], nullptr, 10);
    } else if (a.rfind("--", 0) != 0 && positional < 2) {
      (positional++ == 0 ? case_path : policy_path) = a;
    } else {
      std::fprintf(stderr, "usage: uslc_runtime_loop [CASE.toml] [POLICY.json] [--max-seconds S] "
                           "[--noise FRACTION [--noise-seed N]]\n");
      return 2;
    }
  }
  if (!(max_seconds > 0)) {
    std::fprintf(stderr, "uslc_runtime_loop: --max-seconds must be > 0\n");
    return 2;
  }
  if (!(noise >= 0 && noise < 1)) {
    std::fprintf(stderr, "uslc_runtime_loop: --noise must be in [0, 1)\n");
    return 2;
  }

  constexpr double dt = 1e-3;  // 1 kHz
  try {
    const uslc::TuningCase tc = uslc::load_case(case_path);
    const uslc::Plant plant = uslc::make_plant(tc);
    if (!plant.is_lti()) throw std::invalid_argument("the example simulates LTI plants only");
    const uslc::DiscreteStateSpace d = uslc::discretize_zoh(plant.lti(), dt);

    // Setup: may allocate and throw; everything is validated here.
    rt::Settings<double> s;
    s.pid = rt::pid_config<double>(uslc::make_controller(tc));
    s.sample_time = dt;
    s.amplitude = tc.experiment.amplitude;
    s.window = tc.experiment.duration;
    const uslc::TunerSettings tuner = uslc::make_tuner_settings(tc);
    s.learning = rt::learning<double>(tuner);
    s.safety = rt::safety<double>(tuner.safety);  // the case's [safety], as uslc tune
    rt::HostSelfTuningPid<double> loop(s, uslc::Policy::load(policy_path));
    const rt::Gains<double> initial = loop.committed_gains();
    std::printf("case %s, initial gains kp %g ki %g kd %g\n", tc.name.c_str(), initial.kp, initial.ki, initial.kd);

    Eigen::VectorXd x = Eigen::VectorXd::Zero(d.phi.rows()), next = x;
    std::mt19937_64 rng(noise_seed);
    std::normal_distribution<double> sensor(0.0, 1.0);
    const double noise_std = noise * std::abs(s.amplitude);
    loop.start();
    rt::Status shown = loop.status();
    std::printf("t %9.3f s  status %s\n", 0.0, rt::to_string(shown));
    const long ticks = static_cast<long>(max_seconds / dt);
    long k = 0;
    for (; k < ticks && loop.tuning(); ++k) {
      const double y = (d.c * x)(0) + noise_std * sensor(rng);  // read the sensor
      const double u = loop.update(0.0, y, dt);    // the control law: noexcept, no allocation
      next.noalias() = d.phi * x;                  // the plant holds u for one tick
      next += d.gamma0.col(0) * u;
      x.swap(next);
      if (loop.status() != shown) {
        shown = loop.status();
        std::printf("t %9.3f s  status %s  windows %u  cycles %u  best J %.5g\n", (k + 1) * dt,
                    rt::to_string(shown), loop.counters().windows_started, loop.counters().cycles,
                    loop.best_cost());
      }
    }
    const rt::Counters& c = loop.counters();
    std::printf("after %.3f s: %u windows (%u aborted), %u cycles, %u accepted, %u policy queries\n",
                k * dt, c.windows_started, c.windows_aborted, c.cycles, c.accepted, c.policy_queries);
    if (loop.status() != rt::Status::done) {
      std::printf("not committed: status %s, failure %d, last abort %s; committed gains kp %g ki %g kd %g\n",
                  rt::to_string(loop.status()), static_cast<int>(loop.failure()),
                  rt::to_string(loop.last_abort()),
                  loop.committed_gains().kp, loop.committed_gains().ki, loop.committed_gains().kd);
      return 1;
    }
    std::printf("verified: best J %.5g, verification J %.5g\n", loop.best_cost(), loop.verification_cost());
    loop.commit();  // the caller decides what is saved
    const rt::Gains<double>& g = loop.committed_gains();
    std::printf("committed gains kp %g ki %g kd %g n %g\n", g.kp, g.ki, g.kd, g.n);
    return 0;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "uslc_runtime_loop: %s\n", e.what());
    return 2;
  }
}
