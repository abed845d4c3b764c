#pragma once
//! Resuming an interrupted run on a rig (`uslc tune CASE --plant-process ... --resume DIR`):
//! the experiments a plant transcript recorded are served again, in order, to the same
//! requests, and only the rest run on the plant. The tuner is deterministic, so it asks for the
//! recorded experiments again and the result equals an uninterrupted run's; no experiment that
//! was answered runs twice.

#include <filesystem>
#include <functional>
#include <memory>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "uslc/tuning/environment.hpp"

namespace uslc {

//! One answered experiment of a plant transcript: the request uslc sent and the reply line.
struct RecordedExperiment {
  nlohmann::json request;  //!< {"type": "experiment", "id", "gains", "settings", "controller"}
  std::string reply;       //!< the peer's reply line, as parse_experiment_reply reads it
};

//! The answered experiments of a plant transcript (docs/PROTOCOL.md, "Resuming"), in order:
//! each experiment request followed by the peer's response to its id. A session (from its
//! "started" line) ends at its first request without a reply (the experiment the interruption
//! cut short runs again), at an error and at an error reply; a later session (a resumed run's)
//! continues the record. Throws std::invalid_argument naming the file and line for a file that
//! cannot be read, a line that is not a transcript entry, ids that are not 1, 2, 3, ..., a line
//! over 256 MiB or a file over 2 GiB.
std::vector<RecordedExperiment> read_transcript(const std::filesystem::path& file);

//! The transcript lines of `record`, as a run that performed it would have written them (for
//! the resumed run's own transcript, so that it can be resumed in turn).
std::vector<std::string> transcript_lines(const std::vector<RecordedExperiment>& record);

class ResumedEnvironment : public Environment {
 public:
  //! Makes the live environment once the record is used up; its argument is the number of
  //! experiments already done (the live peer's ids continue after it).
  using LiveFactory = std::function<std::unique_ptr<Environment>(int experiments_done)>;

  ResumedEnvironment(std::vector<RecordedExperiment> record, PidSettings controller,
                     ExperimentSettings settings, LiveFactory make_live);
  //! A recorded experiment while there is one: its request must equal the one this run would
  //! send (same id, gains, settings, controller and, from a protocol 2 peer, safety bounds),
  //! else std::invalid_argument says which experiment and what differs (the case or its gains,
  //! the seed or uslc changed); then the live environment's.
  StepResponse run(const PidGains& gains) override;
  StepResponse run_window(const PidGains& gains, double duration) override;
  //! Checked against the recorded requests' bounds, and passed on to the live environment.
  void set_abort_limits(const SafetyLimits& limits) override;
  const ExperimentSettings& settings() const override { return settings_; }
  const PidSettings& controller() const override { return controller_; }
  std::string describe() const override;
  //! The live environment, once made (nullptr while the record lasts).
  Environment* live() const { return live_.get(); }
  int recorded() const { return static_cast<int>(record_.size()); }

 private:
  std::vector<RecordedExperiment> record_;
  PidSettings controller_;
  ExperimentSettings settings_;
  LiveFactory make_live_;
  std::unique_ptr<Environment> live_;
  std::optional<SafetyLimits> abort_;

  //! The next experiment, on the settings' window or on `duration`.
  StepResponse next(const PidGains& gains, std::optional<double> duration);
};

}  // namespace uslc
