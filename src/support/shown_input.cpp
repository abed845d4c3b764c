#include "uslc/support/shown_input.hpp"

#include <algorithm>
#include <cstdio>

namespace uslc {

std::string shown_input(std::string_view input) {
  std::string shown;
  shown.reserve(std::min(input.size(), kShownInputLength) + 32);
  for (std::size_t i = 0; i < input.size() && i < kShownInputLength; ++i) {
    const auto c = static_cast<unsigned char>(input[i]);
    shown += c < 0x20 || c == 0x7f ? '?' : static_cast<char>(c);
  }
  if (input.size() > kShownInputLength)
    shown += "... (" + std::to_string(input.size()) + " characters)";
  return shown;
}

std::string shown_number(double value) { return shown_number(value, 6); }

std::string shown_number(double value, int significant_digits) {
  char buffer[40];
  std::snprintf(buffer, sizeof buffer, "%.*g", std::clamp(significant_digits, 1, 17), value);
  return buffer;
}

}  // namespace uslc
