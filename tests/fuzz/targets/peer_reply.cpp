// Fuzz target: one reply line of a --plant-process peer to an experiment request
// (docs/PROTOCOL.md): any line gives one of the reply kinds, never a crash; read both as
// protocol 1 (no bounds) and as protocol 2 (the bounds the request carried, "aborted" checked).

#include <cstddef>
#include <cstdint>
#include <string_view>

#include "uslc/tuning/process_environment.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string_view line(reinterpret_cast<const char*>(data), size);
  uslc::ExperimentSettings settings;  // experiment 1 of 1 s at 1 ms from t0 = 0
  settings.duration = 1.0;
  settings.sample_time = 1e-3;
  (void)uslc::parse_experiment_reply(line, 1, settings);
  uslc::SafetyLimits bounds;  // |u| <= 100 and y in [-1, 2], 3 samples in a row
  bounds.y_min = -1.0;
  bounds.y_max = 2.0;
  bounds.max_abs_u = 100.0;
  (void)uslc::parse_experiment_reply(line, 1, settings, &bounds);
  return 0;
}
