// Fuzz target: the model-file reader (policy JSON, docs/POLICY.md) and a query of the policy it
// gives. The checksum is recomputed before the checks, so the fuzzer reaches the structure
// checks behind it (a wrong checksum is refused first; test_model_file covers that). Any JSON
// either gives a valid model or is refused with std::runtime_error / std::invalid_argument.

#include "uslc/policy/model_file.hpp"

#include <array>
#include <cstddef>
#include <cstdint>
#include <nlohmann/json.hpp>
#include <stdexcept>
#include <string_view>

#include "uslc/policy/policy.hpp"
#include "uslc/io/json_bounded.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  nlohmann::json doc;
  try {  // as load_model parses
    doc = uslc::parse_json_bounded(std::string_view(reinterpret_cast<const char*>(data), size));
  } catch (const std::exception&) {
    return 0;  // load_model refuses it as corrupt
  }
  if (doc.is_object()) doc["checksum"] = uslc::model_checksum(doc);
  try {
    const uslc::Policy policy(uslc::model_from_json(doc, uslc::feature_names()));
    std::array<double, uslc::kFeatureCount> features{};
    std::array<double, uslc::kPolicyOutputCount> delta{};
    (void)policy.predict(features, delta);
  } catch (const std::invalid_argument&) {
  } catch (const std::runtime_error&) {
  }
  return 0;
}
