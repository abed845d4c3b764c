// uslc: Universal Self-Learning Control. Results go to stdout, progress to stderr, and any
// error becomes one line on stderr with exit code 2.

#include <fmt/format.h>
#include <malloc.h>

#include <csignal>
#include <string>

#include <charconv>
#include <cmath>
#include <cstdio>
#include <iostream>
#include <limits>
#include <new>
#include <optional>
#include <vector>

#include "commands.hpp"
#include "uslc/support/shown_input.hpp"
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
      throw UsageError(option + ": '" + uslc::shown_input(item) + "' is not a number");
    out.push_back(v);
    if (comma == std::string::npos) break;
    start = comma + 1;
  }
  return out;
}

PidSettings parse_pid_option(const std::string& text) {
  const std::vector<double> v = parse_number_list(text, "--pid");
  if (v.size() != 3 && v.size() != 4)
    throw UsageError("--pid: expected KP,KI,KD[,N], got '" + shown_input(text) + "'");
  PidSettings pid;
  pid.gains = {v[0], v[1], v[2], v.size() == 4 ? v[3] : 100.0};
  pid.validate();
  return pid;
}

namespace {


//! The value of an option as a finite double, if it is one.
std::optional<double> as_number(const std::string& text) {
  double v = 0.0;
  const char* first = text.data();
  const char* last = first + text.size();
  const auto [end, ec] = std::from_chars(first, last, v);
  if (first == last || ec != std::errc() || end != last || !std::isfinite(v)) return std::nullopt;
  return v;
}

std::optional<long long> as_whole(const std::string& text) {
  long long v = 0;
  const char* first = text.data();
  const char* last = first + text.size();
  const auto [end, ec] = std::from_chars(first, last, v);
  if (first == last || ec != std::errc() || end != last) return std::nullopt;
  return v;
}

CLI::Validator number_check(std::function<bool(double)> ok, std::string rule) {
  return CLI::Validator(
      [ok = std::move(ok), rule](std::string& text) -> std::string {
        const std::optional<double> v = as_number(text);
        if (!v)
          return "must be a finite number " + rule + ", got '" + uslc::shown_input(text) + "'";
        if (!ok(*v)) return "must be " + rule + ", got " + uslc::shown_input(text);
        return {};
      },
      rule);
}

CLI::Validator whole_check(long long lo, long long hi, std::string rule) {
  return CLI::Validator(
      [lo, hi, rule](std::string& text) -> std::string {
        const std::optional<long long> v = as_whole(text);
        if (!v) return "must be an integer " + rule + ", got '" + uslc::shown_input(text) + "'";
        if (*v < lo || *v > hi) return "must be " + rule + ", got " + uslc::shown_input(text);
        return {};
      },
      rule);
}

}  // namespace

void add_sensor_options(CLI::App& cmd, SensorFlags& f) {
  cmd.add_option("--noise-time", f.noise_time,
                 "Coloured noise: --noise low-pass filtered, first order with this time constant "
                 "[s], the same std (default: white)")
      ->check(at_least(0.0));
  cmd.add_option("--drift", f.drift,
                 "Sensor drift: the measured output drifts by this fraction of |amplitude| over "
                 "the window, linearly from t = 0 (either sign)")
      ->check(in_range(-1e6, 1e6));
  cmd.add_option("--quantum", f.quantum,
                 "Sensor resolution: every measured sample rounded to a multiple of this fraction "
                 "of |amplitude| (0.001: 0.1 %; default: none)")
      ->check(in_range(0.0, 1.0));
}

CLI::Validator at_least(double min) {
  return number_check([min](double v) { return v >= min; }, ">= " + shown_number(min));
}
CLI::Validator above(double min) {
  return number_check([min](double v) { return v > min; }, "> " + shown_number(min));
}
CLI::Validator in_range(double lo, double hi) {
  return number_check([lo, hi](double v) { return v >= lo && v <= hi; },
                      "in [" + shown_number(lo) + ", " + shown_number(hi) + "]");
}
CLI::Validator whole_at_least(long long min) {
  return whole_check(min, std::numeric_limits<long long>::max(), ">= " + std::to_string(min));
}
CLI::Validator whole_in_range(long long lo, long long hi) {
  return whole_check(lo, hi, "in [" + std::to_string(lo) + ", " + std::to_string(hi) + "]");
}

}  // namespace uslc::cli

//! CLI11 writes "--epochs: must be ..."; the check's words read better without the colon.
std::string parse_error_text(const CLI::ParseError& e) {
  std::string text = e.what();
  const std::size_t colon = text.find(": must be ");
  if (colon != std::string::npos && text.compare(0, 1, "-") == 0) text.erase(colon, 1);
  return text;
}

int main(int argc, char** argv) {
  // Experiments allocate and free response buffers of a few hundred KiB again and again; keep
  // freed memory in the heap instead of returning it to the kernel and faulting it back in.
  mallopt(M_TRIM_THRESHOLD, 256 << 20);
  mallopt(M_MMAP_THRESHOLD, 32 << 20);
  CLI::App app{"uslc: Universal Self-Learning Control - tune a PID loop without a plant model"};
  app.require_subcommand(1);
  app.set_version_flag("--version", uslc::cli::version_text(), "Print the version and exit");
  namespace cli = uslc::cli;
  const std::vector<std::pair<std::string, cli::Action>> commands = {
      {"step", cli::add_step_command(app)},       {"tune", cli::add_tune_command(app)},
      {"dataset", cli::add_dataset_command(app)}, {"train", cli::add_train_command(app)},
      {"policy", cli::add_policy_command(app)},   {"bench", cli::add_bench_command(app)},
      {"reproduce", cli::add_reproduce_command(app)}, {"margins", cli::add_margins_command(app)},
  };
  try {
    app.parse(argc, argv);
  } catch (const CLI::CallForHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForAllHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForVersion& e) {
    return app.exit(e);
  } catch (const CLI::ParseError& e) {
    std::cerr << "uslc: error: " << parse_error_text(e) << "\n";
    return 2;
  }
  try {
    for (const auto& [name, run] : commands)
      if (app.got_subcommand(name)) return run();
  } catch (const std::bad_alloc&) {
    // Sizes are checked up front against stated maxima; this is the last line of defence.
    std::cerr << "uslc: error: out of memory: a size asked for (plants, rows, layer widths, "
                 "samples) is larger than this machine can hold\n";
    return 2;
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
