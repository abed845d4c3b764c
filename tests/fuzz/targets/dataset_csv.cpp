// Fuzz target: the dataset reader (CSV from uslc dataset, read by uslc train and policy
// evaluate). Any text either gives a table or is refused with std::invalid_argument.

#include <cstddef>
#include <cstdint>
#include <sstream>
#include <stdexcept>
#include <string>

#include "uslc/training/dataset_reader.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  std::istringstream in(std::string(reinterpret_cast<const char*>(data), size));
  try {
    (void)uslc::read_dataset_csv(in, "fuzz.csv");
  } catch (const std::invalid_argument&) {
  }
  return 0;
}
