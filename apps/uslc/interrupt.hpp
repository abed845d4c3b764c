#pragma once
//! SIGINT and SIGTERM end a long command that writes a report folder (tune, reproduce, bench
//! tuning) cleanly: the handler only sets a flag, which the commands check between experiments (and
//! a plant process's waits check while waiting); the Interrupted exception then unwinds, so
//! temporary report folders are removed and a plant process gets its last word. A second signal
//! ends uslc at once (the default action).

#include <stdexcept>

namespace uslc::cli {

//! Thrown where an interruption is noticed; main() prints one line and exits with status 2.
class Interrupted : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

//! Installs the handlers of SIGINT and SIGTERM, at the start of a command that checks the flag.
//! The other commands keep the default action: they write their one output at the end, whole.
void install_interrupt_handlers();
//! The signal received (SIGINT, SIGTERM), or 0.
int interrupt_signal() noexcept;
//! Throws Interrupted naming the signal if one was received.
void throw_if_interrupted();

}  // namespace uslc::cli
