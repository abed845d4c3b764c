#pragma once
//! Text placed in the HTML reports.

#include <string>
#include <string_view>

namespace uslc {

//! text with & < > " ' replaced by their entities: safe inside an element and inside a quoted
//! attribute value, so a name from a case file shows as literal text.
std::string html_escape(std::string_view text);

}  // namespace uslc
