// Fuzz target: the case-file reader (TOML text, docs/CASES.md) and what `uslc tune` builds from
// a case before its first experiment: the plant, the morphing schedule, the controller, the
// experiment. Any text either gives a case or is refused with
// std::invalid_argument (std::runtime_error is allowed too: setup code may throw either).

#include "uslc/tuning/case_file.hpp"

#include <cstddef>
#include <cstdint>
#include <stdexcept>
#include <string_view>

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  try {
    const uslc::TuningCase c = uslc::parse_case(text, "fuzz.toml");
    const uslc::Plant plant = uslc::make_plant(c);
    (void)uslc::make_morphing_schedule(c);
    (void)uslc::make_controller(c);
    (void)uslc::make_experiment(c);
  } catch (const std::invalid_argument&) {
  } catch (const std::runtime_error&) {
  }
  return 0;
}
