#include "uslc/methods/summary_margins.hpp"

#include <stdexcept>

namespace uslc {

SummaryMargins summary_margins(const TuningResult& result, const Plant* simulated) {
  if (simulated && simulated->transfer_function()) {
    try {
      return {loop_margins(*simulated->transfer_function(), result.best_gains), "plant model", ""};
    } catch (const std::invalid_argument& e) {
      return {std::nullopt, "none", e.what()};
    }
  }
  const Verification& v = result.verification;
  if (v.margins) return {v.margins, "identified model", ""};
  return {std::nullopt, "none",
          std::string(simulated ? "a nonlinear plant" : "no plant model (a plant process or function)") +
              ", and " +
              (v.ran ? v.margins_why_none : "no verification ran to identify a model from")};
}

SummaryMargins summary_margins(const CaseRun& run) {
  if (!run.simulated) return summary_margins(run.result, nullptr);
  return summary_margins(run.result, run.morphing.empty() ? &run.plant : &run.morphing.back().second);
}

}  // namespace uslc
