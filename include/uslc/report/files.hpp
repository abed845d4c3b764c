#pragma once
//! Data files of reports; they are written with write_file_atomically (uslc/io/files.hpp).

#include <string>

#include "uslc/experiment/step_experiment.hpp"
#include "uslc/io/files.hpp"

namespace uslc {

//! CSV with header t,r,y,u and one line per sample (%.17g: round-trips exactly).
std::string response_csv(const StepResponse& response);

}  // namespace uslc
