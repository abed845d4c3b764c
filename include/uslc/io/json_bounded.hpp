#pragma once
//! Parsing JSON that comes from outside (model files, peer replies) with a bound on its
//! nesting: dump() and copies of a document recurse once per level, so a model file of 400 KB
//! of '[' overflowed the stack (found while fuzzing). Every document uslc reads is a few levels
//! deep.

#include <nlohmann/json.hpp>
#include <stdexcept>
#include <string>
#include <string_view>

namespace uslc {

inline constexpr int kMaxJsonDepth = 64;

//! Nesting deeper than kMaxJsonDepth.
class JsonTooDeep : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

//! nlohmann::json::parse(text), refusing nesting deeper than kMaxJsonDepth with JsonTooDeep
//! while parsing, before any recursive operation; invalid JSON throws as json::parse does.
inline nlohmann::json parse_json_bounded(std::string_view text) {
  return nlohmann::json::parse(text, [](int depth, nlohmann::json::parse_event_t, nlohmann::json&) {
    if (depth > kMaxJsonDepth)
      throw JsonTooDeep("JSON nested deeper than " + std::to_string(kMaxJsonDepth) + " levels");
    return true;
  });
}

}  // namespace uslc
