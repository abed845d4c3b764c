#pragma once
//! Subcommands of the uslc CLI: each registers its options and returns the action to run.

#include <CLI/CLI.hpp>
#include <filesystem>
#include <functional>
#include <stdexcept>
#include <string>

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

//! A data file of the project (model, cases): as given if it exists, else relative to the
//! source tree uslc was built from. Throws UsageError naming the places tried.
std::filesystem::path find_data_file(const std::filesystem::path& path);

//! "90,3,1" or "90,3,1,100" -> values; throws UsageError naming the option.
std::vector<double> parse_number_list(const std::string& text, const std::string& option);

}  // namespace uslc::cli
