#pragma once
//! Subcommands of the uslc CLI: each registers its options and returns the action to run.

#include <CLI/CLI.hpp>
#include <cmath>
#include <filesystem>
#include <functional>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

#include "uslc/control/pid.hpp"
#include "uslc/experiment/step_experiment.hpp"

namespace uslc::cli {

//! A user error: printed as one line on stderr, exit code 2.
class UsageError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

using Action = std::function<int()>;

Action add_step_command(CLI::App& app);
Action add_bench_command(CLI::App& app);
Action add_bench_tuning_command(CLI::App& bench);  //!< `uslc bench tuning`, under bench
Action add_dataset_command(CLI::App& app);
Action add_tune_command(CLI::App& app);
Action add_train_command(CLI::App& app);
Action add_policy_command(CLI::App& app);
Action add_reproduce_command(CLI::App& app);
Action add_margins_command(CLI::App& app);

//! What uslc --version prints: "uslc <version>" and the git describe of the checkout at configure
//! time if there was one (generated from cmake/version.cpp.in).
std::string version_text();

//! A data file of the project (model, cases): as given if it exists, else relative to the
//! source tree uslc was built from. Throws UsageError naming the places tried.
std::filesystem::path find_data_file(const std::filesystem::path& path);

//! Checks of a numeric option whose failures read as words: "--epochs: must be >= 1, got 0"
//! (CLI11's Range prints "0 not in range 1 to 1.797e308"). at_least / above: a finite number >= or
//! > min; in_range: in [lo, hi]; whole_at_least: an integer >= min (so "-1" is refused before
//! an unsigned option wraps it round).
CLI::Validator at_least(double min);
CLI::Validator above(double min);
CLI::Validator in_range(double lo, double hi);
CLI::Validator whole_at_least(long long min);
CLI::Validator whole_in_range(long long lo, long long hi);

//! --noise-time S, --drift FRACTION and --quantum FRACTION of the experiment commands (step,
//! tune): the noise's colour, a sensor drift and its resolution, beyond white noise (issue 20).
struct SensorFlags {
  std::optional<double> noise_time;  //!< coloured noise's time constant [s]
  std::optional<double> drift;       //!< over the window, a fraction of |amplitude|
  std::optional<double> quantum;     //!< the resolution, a fraction of |amplitude|
};
void add_sensor_options(CLI::App& cmd, SensorFlags& flags);
//! Sets them on an experiment (ExperimentSettings, a case's CaseExperiment): drift FRACTION of
//! |amplitude| over its window (t0 to duration), the quantum FRACTION of |amplitude|.
template <class Experiment>
void apply_sensor_flags(Experiment& x, const SensorFlags& f) {
  if (f.noise_time) x.noise_time = *f.noise_time;
  if (f.drift) x.drift = *f.drift * std::abs(x.amplitude) / (x.duration - x.t0);
  if (f.quantum) x.quantum = *f.quantum * std::abs(x.amplitude);
}

//! "90,3,1" or "90,3,1,100" -> values; throws UsageError naming the option.
std::vector<double> parse_number_list(const std::string& text, const std::string& option);

//! --pid KP,KI,KD[,N] (N defaults to 100) -> validated settings; throws UsageError.
PidSettings parse_pid_option(const std::string& text);

}  // namespace uslc::cli
