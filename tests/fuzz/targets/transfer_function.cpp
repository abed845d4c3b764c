// Fuzz target: the transfer-function parser (docs/PLANTS.md). Any text either parses or is
// refused with std::invalid_argument; a parsed function prints as text that parses again to
// the same text (to_string's contract).

#include "uslc/plant/transfer_function.hpp"

#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <stdexcept>
#include <string_view>

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  uslc::TransferFunction tf;
  try {
    tf = uslc::parse_transfer_function(text);
  } catch (const std::invalid_argument&) {
    return 0;
  }
  const std::string printed = tf.to_string();
  if (uslc::parse_transfer_function(printed).to_string() != printed) std::abort();
  return 0;
}
