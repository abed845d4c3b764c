// uslc: Universal Self-Learning Control. Results go to stdout, progress to stderr, and any
// error becomes one line on stderr with exit code 2.

#include <malloc.h>

#include <csignal>
#include <string>

#include <charconv>
#include <cstdio>
#include <iostream>
#include <vector>

#include "commands.hpp"
#include "interrupt.hpp"

namespace uslc::cli {

std::vector<double> parse_number_list(const std::string& text, const std::string& option) {
  std::vector<double> out;
  std::size_t start = 0;
  while (true) {
    const std::size_t comma = text.find(',', start);
    const std::string item = text.substr(start, comma == std::string::npos ? std::string::npos : comma - start);
    double v = 0.0;
    const char* first = item.data();
    const char* last = item.data() + item.size();
    while (first < last && *first == ' ') ++first;
    while (last > first && last[-1] == ' ') --last;
    const auto [end, ec] = std::from_chars(first, last, v);
    if (first == last || ec != std::errc() || end != last)
      throw UsageError(option + ": '" + item + "' is not a number");
    out.push_back(v);
    if (comma == std::string::npos) break;
    start = comma + 1;
  }
  return out;
}

}  // namespace uslc::cli

int main(int argc, char** argv) {
  // Experiments allocate and free response buffers of a few hundred KiB again and again; keep
  // freed memory in the heap instead of returning it to the kernel and faulting it back in.
  mallopt(M_TRIM_THRESHOLD, 256 << 20);
  mallopt(M_MMAP_THRESHOLD, 32 << 20);
  CLI::App app{"uslc: Universal Self-Learning Control - tune a PID loop without a plant model"};
  app.require_subcommand(1);
  namespace cli = uslc::cli;
  const std::vector<std::pair<std::string, cli::Action>> commands = {
      {"step", cli::add_step_command(app)},       {"tune", cli::add_tune_command(app)},
      {"dataset", cli::add_dataset_command(app)}, {"train", cli::add_train_command(app)},
      {"policy", cli::add_policy_command(app)},   {"bench", cli::add_bench_command(app)},
      {"reproduce", cli::add_reproduce_command(app)},
  };
  try {
    app.parse(argc, argv);
  } catch (const CLI::CallForHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForAllHelp& e) {
    return app.exit(e);
  } catch (const CLI::ParseError& e) {
    std::cerr << "uslc: error: " << e.what() << "\n";
    return 2;
  }
  try {
    for (const auto& [name, run] : commands)
      if (app.got_subcommand(name)) return run();
  } catch (const std::exception& e) {
    // An error caused by Ctrl-C or a kill (a plant process's interrupted wait) says so.
    const int sig = cli::interrupt_signal();
    const std::string message = e.what();
    const bool says_so = message.rfind("interrupted", 0) == 0;
    std::cerr << "uslc: error: "
              << (sig && !says_so ? std::string(sig == SIGINT ? "interrupted by SIGINT: " : "interrupted by SIGTERM: ")
                                  : std::string())
              << message << "\n";
    return 2;
  }
  return 2;
}
