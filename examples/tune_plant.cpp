// Tunes the PID of a delayed process exp(-2s)/(10s+1) online with uslc's shipped policy and
// prints the learned gains. Built against the installed package (tests/consumer/) as
// find_package(uslc) + uslc::uslc; the policy is found in the installation, no path needed.
#include <cstdio>

#include "uslc/tuning/case_file.hpp"
#include "uslc/methods/case_runner.hpp"
#include "uslc/tuning/data_files.hpp"

int main() {
  const uslc::TuningCase tc = uslc::parse_case(R"toml(
    [plant]
    transfer_function = "exp(-2*s)/(10*s+1)"
    [controller]
    kp = 1.0
    ki = 0.1
    kd = 0.5
    [experiment]
    duration = 60.0
    sample_time = 0.02
    [learning]
    cycles = 30
  )toml",
                                               "tune_plant");
  const uslc::TuningResult r = uslc::run_case(tc).result;
  const uslc::PidGains& g = r.best_gains;
  std::printf("policy %s\n", uslc::shipped_policy_path().c_str());
  std::printf("learned Kp=%.6g Ki=%.6g Kd=%.6g N=%g, J %.4g -> %.4g in %d experiments\n", g.kp,
              g.ki, g.kd, g.n, r.initial_cost, r.best_cost, r.experiments);
  return r.best_cost < r.initial_cost ? 0 : 1;
}
