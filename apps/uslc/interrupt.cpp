#include "interrupt.hpp"

#include <signal.h>

#include <csignal>
#include <string>

namespace uslc::cli {
namespace {

volatile std::sig_atomic_t received = 0;

extern "C" void on_signal(int sig) { received = sig; }  // async-signal-safe: one store

}  // namespace

void install_interrupt_handlers() {
  struct sigaction action {};
  action.sa_handler = on_signal;
  sigemptyset(&action.sa_mask);
  action.sa_flags = SA_RESETHAND;  // a second signal takes the default action: ends uslc now
  sigaction(SIGINT, &action, nullptr);
  sigaction(SIGTERM, &action, nullptr);
}

int interrupt_signal() noexcept { return received; }

void throw_if_interrupted() {
  if (const int sig = received)
    throw Interrupted(std::string("interrupted by ") + (sig == SIGINT    ? "SIGINT"
                                                        : sig == SIGTERM ? "SIGTERM"
                                                                         : "a signal"));
}

}  // namespace uslc::cli
