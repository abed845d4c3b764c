#pragma once
//! Runs another program to its end without a shell: posix_spawnp with an argument vector, so no
//! quoting, globbing or $VAR expansion can happen to a path or a name that came from outside.

#include <filesystem>
#include <string>
#include <vector>

namespace uslc {

//! Where a stream of the program goes.
enum class ProgramOutput {
  capture,  //!< into ProgramResult (out or err)
  inherit,  //!< uslc's own stream
  discard   //!< /dev/null
};

struct ProgramRun {
  //! The program and its arguments; argv[0] is looked up in PATH unless it contains a '/'.
  std::vector<std::string> argv;
  std::string input;  //!< written to its stdin, which is then closed (empty: EOF at once)
  std::filesystem::path working_directory;  //!< empty: uslc's
  ProgramOutput stdout_to = ProgramOutput::capture;
  ProgramOutput stderr_to = ProgramOutput::capture;
  //! Longest run [s]; then the program is killed (SIGKILL). 0: no limit.
  double timeout = 0.0;
};

struct ProgramResult {
  int wait_status = 0;     //!< as waitpid gives it
  bool timed_out = false;  //!< killed at the timeout
  std::string out, err;    //!< captured stdout and stderr
  //! Exited with status 0 (not killed, not timed out).
  bool succeeded() const;
  //! "exited with status 3", "was killed by signal 9 (Killed)", "timed out after 5 s".
  std::string describe() const;
};

//! Runs the program to its end. Only stdin, stdout and stderr reach it (uslc's other descriptors
//! are close-on-exec); it starts with SIGPIPE at its default and no signal blocked. A write to
//! a program that stopped reading never raises SIGPIPE in uslc. Throws std::runtime_error naming
//! the program if it cannot be started (not found, not executable, no such working directory).
ProgramResult run_program(const ProgramRun& run);

}  // namespace uslc
