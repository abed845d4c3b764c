#include "uslc/report/gnuplot.hpp"

#include <stdexcept>

#include "uslc/io/process.hpp"

namespace uslc {

std::string gnuplot_string(std::string_view text) {
  // Pieces between quotes in single quotes, each quote as "'", joined by gnuplot's '.'
  // (gnuplot 5.4 misreads '' next to another '' or at the start of a string).
  std::string out, piece;
  const auto flush = [&] {
    if (piece.empty()) return;
    if (!out.empty()) out += '.';
    out += '\'' + piece + '\'';
    piece.clear();
  };
  for (const char ch : text) {
    const unsigned char c = static_cast<unsigned char>(ch);
    if (ch == '\'') {
      flush();
      out += out.empty() ? "\"'\"" : ".\"'\"";
    } else {
      piece += c < 0x20 || c == 0x7f ? ' ' : ch;
    }
  }
  flush();
  return out.empty() ? "''" : out;
}

void run_gnuplot(const std::filesystem::path& folder, const std::string& script,
                 std::string_view what) {
  ProgramRun run;
  run.argv = {"gnuplot"};
  run.input = script;
  run.working_directory = folder;
  run.stdout_to = ProgramOutput::capture;
  run.stderr_to = ProgramOutput::capture;
  run.timeout = 600.0;
  ProgramResult result;
  try {
    result = run_program(run);
  } catch (const std::runtime_error& e) {
    throw std::runtime_error(std::string(what) + ": " + e.what() +
                             " (is gnuplot installed? run scripts/setup)");
  }
  if (result.succeeded()) return;
  std::string message = result.err.empty() ? result.out : result.err;
  while (!message.empty() && (message.back() == '\n' || message.back() == ' ')) message.pop_back();
  if (message.size() > 400) message = message.substr(0, 397) + "...";
  throw std::runtime_error(std::string(what) + ": gnuplot " + result.describe() +
                           (message.empty() ? std::string() : ": " + message));
}

}  // namespace uslc
