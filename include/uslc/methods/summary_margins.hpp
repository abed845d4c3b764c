#pragma once
//! The stability margins an engineer's summary of a run shows (`uslc tune`'s and uslc.tune's):
//! on the plant model where the run simulated a transfer function, else on the model the
//! verification identified from its response (Verification::margins); none when neither exists
//! (never invented).

#include <optional>
#include <string>

#include "uslc/analysis/loop_margins.hpp"
#include "uslc/methods/case_runner.hpp"

namespace uslc {

struct SummaryMargins {
  std::optional<LoopMargins> margins;
  std::string model;  //!< "plant model", "identified model" or "none"
  std::string why;    //!< for "none": why there is no model
};

//! The margins of result.best_gains: on `simulated`'s transfer function if it has one (the
//! plant the run simulated; nullptr for a plant process or a plant function), else the
//! verification's on its identified model.
SummaryMargins summary_margins(const TuningResult& result, const Plant* simulated);

//! The same for a case run: the plant of its last experiment, when it was simulated.
SummaryMargins summary_margins(const CaseRun& run);

}  // namespace uslc
