#pragma once
//! How an input from outside (a case value, a transfer function, a peer's line, an argument) is
//! echoed in a message: cut, and unable to spoof a second line; and how a number is.

#include <cstddef>
#include <string>
#include <string_view>

namespace uslc {

//! Inputs longer than this are cut in messages [characters].
inline constexpr std::size_t kShownInputLength = 80;

//! The first kShownInputLength characters of `input`, control characters replaced by '?', and
//! "..." (with the full length) if it was cut; no quotes added.
std::string shown_input(std::string_view input);

//! A number as messages show it: printf's %g (six significant digits; "inf", "nan").
std::string shown_number(double value);
//! With this many significant digits (1 to 17): %.Ng.
std::string shown_number(double value, int significant_digits);

}  // namespace uslc
