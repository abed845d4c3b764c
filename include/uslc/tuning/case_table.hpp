#pragma once
//! Cases from a TOML table built in memory (the Python module builds one from its keyword
//! arguments): the checks, defaults and messages of parse_case, so a table given from Python
//! fails and defaults exactly as the same table in a case file (messages without line numbers).
//! Needs toml++ (Debian libtomlplusplus-dev) in the including target.

#include <toml++/toml.h>

#include <string_view>

#include "uslc/tuning/case_file.hpp"

namespace uslc {

//! parse_case on a table. With require_plant false a missing [plant] is accepted (the
//! experiments run in the caller's own Environment, see run_case_in); the case's plant is then
//! neither a transfer function nor a nonlinear plant and make_plant throws.
TuningCase parse_case(const toml::table& root, std::string_view source_name,
                      bool require_plant = true);

}  // namespace uslc
