// Google Benchmark: the model-free Ms estimate on one recorded step response (the tuner runs it
// after every experiment).

#include <benchmark/benchmark.h>

#include "uslc/experiment/step_experiment.hpp"
#include "uslc/metrics/evaluation.hpp"
#include "uslc/metrics/sensitivity.hpp"

namespace {

uslc::StepResponse g2a_response(int n) {
  uslc::PidSettings pid;
  pid.gains = {4.0, 2.0, 0.5, 100.0};
  uslc::ExperimentSettings s;
  s.duration = 10.0;
  s.sample_time = s.duration / (n - 1);
  return uslc::run_step_experiment(
      uslc::Plant(uslc::parse_transfer_function(
          "(0.069s^2+8.41s+0.91)/(s^4+25.14s^3+161.8s^2+16.75s+1.28)")),
      pid, s);
}

void BM_SensitivityPeak(benchmark::State& state) {
  const uslc::StepResponse r = g2a_response(static_cast<int>(state.range(0)));
  uslc::SampledResponse v;
  v.t = r.t;
  v.y = r.y;
  v.u = r.u;
  v.amplitude = r.amplitude;
  for (auto _ : state) benchmark::DoNotOptimize(uslc::estimate_sensitivity_peak(v));
  state.SetItemsProcessed(state.iterations() * state.range(0));
}
BENCHMARK(BM_SensitivityPeak)->Arg(1500)->Arg(4000)->Arg(10000)->Unit(benchmark::kMicrosecond);

}  // namespace
