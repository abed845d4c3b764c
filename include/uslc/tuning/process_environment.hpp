#pragma once
//! An Environment whose experiments run in an external program (a real plant's driver, a
//! simulator in another language), spoken to over its stdin/stdout in JSON lines.
//! The protocol, its errors and timeouts are described in docs/PROTOCOL.md.

#include <cstddef>
#include <filesystem>
#include <functional>
#include <memory>
#include <optional>
#include <nlohmann/json.hpp>
#include <string>
#include <string_view>
#include <vector>

#include "uslc/tuning/environment.hpp"

namespace uslc {

//! The protocol versions uslc speaks: 1 (the peer runs every experiment whole) to 2 (the request
//! carries the safety bounds and the peer stops itself where the loop crosses one). uslc's hello
//! names both; the peer's hello picks one (docs/PROTOCOL.md).
inline constexpr int kPlantProtocolMinVersion = 1;
inline constexpr int kPlantProtocolVersion = 2;

struct ProcessOptions {
  //! The program and its arguments, started without a shell; argv[0] is looked up in PATH
  //! unless it contains a '/'.
  std::vector<std::string> argv;
  double timeout = 60.0;          //!< longest wait for the answer to one experiment [s]
  double startup_timeout = 10.0;  //!< longest wait for the peer's hello [s]
  //! After bye (and closing the peer's stdin) the wait for the peer to exit [s]; then SIGTERM,
  //! the same wait again, then SIGKILL.
  double exit_timeout = 2.0;
  //! Transcript as JSON lines, written and flushed line by line (truncated at the start);
  //! empty: kept in memory only.
  std::filesystem::path log;
  //! The peer's stderr is appended to this file; empty: it shares uslc's stderr.
  std::filesystem::path stderr_log;
  //! A reply line longer than this is a protocol error [bytes].
  std::size_t max_line_bytes = std::size_t{256} << 20;
  //! Keep the transcript in memory as well (transcript()); off saves memory on long runs.
  bool keep_transcript = true;
  //! Asked every 100 ms while waiting for the peer (and between experiments); when it returns
  //! true (the user pressed Ctrl-C), the wait ends as a failure: run() throws, the peer gets its
  //! last word (bye with the safe gains) and is stopped. Empty: never.
  std::function<bool()> stop_requested;
  //! The id of the first experiment (a resumed run continues the record's ids).
  int first_id = 1;
  //! Append to `log` instead of truncating it (a resumed run's log starts with the old record).
  bool append_log = false;
  //! Told once, after the handshake, when the peer speaks protocol 1 and so cannot stop an
  //! experiment at a safety bound. Empty: not told.
  std::function<void(const std::string&)> warn;
  //! Throws std::invalid_argument naming the bad value (empty argv, non-positive timeouts).
  void validate() const;
};

//! The protocol's experiment request (docs/PROTOCOL.md): {"type": "experiment", "id", "gains",
//! "settings", "controller"}; the noise seed is the settings' plus id - 1.
nlohmann::json experiment_request(int id, const PidGains& gains, const ExperimentSettings& settings,
                                  const PidSettings& controller);
//! The request's "safety" object of protocol 2: the bounds at which the peer stops the
//! experiment (null: unbounded) and the samples in a row that make a crossing; the peer's
//! fallback, "safe_gains", is added by the sender.
nlohmann::json abort_bounds(const SafetyLimits& limits);
//! What one reply line to an experiment request says (parse_experiment_reply).
struct ExperimentReply {
  enum class Kind {
    response,     //!< a valid response: `response` holds it
    peer_error,   //!< a message of type "error": `problem` holds the peer's message
    not_json,     //!< the line is not JSON
    not_message,  //!< JSON without a string "type"
    invalid       //!< a message that breaks the protocol: `problem` says how
  };
  Kind kind = Kind::invalid;
  std::string problem;
  StepResponse response;  //!< cut at the first diverged sample, r and e filled
};

//! Parses and checks one reply line of the peer to experiment `id` run under `settings`
//! (docs/PROTOCOL.md). With `abort_limits` (protocol 2, the bounds the request carried) a reply
//! may say "aborted": true, and must then end past one of them (else it is invalid: the peer
//! lied); without (protocol 1) the key is ignored. Any line gives an answer; only
//! std::bad_alloc is thrown.
ExperimentReply parse_experiment_reply(std::string_view line, int id, const ExperimentSettings& settings,
                                       const SafetyLimits* abort_limits = nullptr);

//! Starts the peer, shakes hands and runs every experiment by one request and one reply.
//! uslc's last word to a peer still alive, on every outcome (the end, an error, a timeout, an
//! interruption), is {"type":"bye","gains":...}: the safe gains (set_safe_gains(); at first
//! the controller's initial gains) the plant is to be left on.
//! Every failure of the peer (it exits, hangs past the timeout, answers garbage or a reply
//! that breaks the protocol) throws std::runtime_error naming the program, the experiment and
//! the cause; the peer is then stopped and every later run() throws. A reply of type "error"
//! throws as well but keeps the peer: the next run() may succeed. The transcript (file and
//! memory) holds every line sent and received up to and including the failure.
//! Writes to the peer never raise SIGPIPE: the signal is blocked in the writing thread and a
//! pending one consumed, so a closed pipe is an EPIPE error (the process disposition of SIGPIPE
//! is left alone).
class ProcessEnvironment : public Environment {
 public:
  //! Starts the program and waits for its hello. Throws std::invalid_argument on invalid
  //! options or settings, std::runtime_error if the program cannot be started or fails the
  //! handshake.
  ProcessEnvironment(ProcessOptions options, PidSettings controller, ExperimentSettings settings);
  //! Sends bye, closes the peer's stdin and waits for it to exit (exit_timeout), then stops it
  //! with SIGTERM and SIGKILL. Never throws.
  ~ProcessEnvironment() override;
  ProcessEnvironment(const ProcessEnvironment&) = delete;
  ProcessEnvironment& operator=(const ProcessEnvironment&) = delete;

  //! One experiment (id = first_id - 1 + experiments() after the increment). The
  //! response's r is the settings' step (amplitude from t0 on), e = r - y; it is marked diverged
  //! and cut at the first sample where y or u is not finite (null on the wire) or
  //! |y| > divergence_limit * max(1, |amplitude|), or where the peer says "diverged": true.
  StepResponse run(const PidGains& gains) override;
  //! The request carries the window: the peer runs it.
  StepResponse run_window(const PidGains& gains, double duration) override;
  //! The open-loop step (docs/PROTOCOL.md, "The open-loop step"): an experiment request with
  //! settings.open_loop true, the plant's input stepping from 0 to `amplitude` at t0, no
  //! controller, over `duration` [s]; the first experiment of a plant nobody has a model of. Under
  //! protocol 2 it carries the bounds set (set_abort_limits) and the peer stops where y or u
  //! crosses one. Counts as an experiment. sample_time > 0 samples it so (the open-loop probe's
  //! windows grow, each at 2,000 samples); 0 keeps the environment's. Throws
  //! std::invalid_argument for an amplitude that is zero or not finite, a duration not after t0
  //! or a sample time not finite or < 0.
  StepResponse run_open_loop_step(double amplitude, double duration, double sample_time = 0.0);
  //! A relay test (docs/PROTOCOL.md, "The relay test"): an experiment request whose settings
  //! carry "relay": {"amplitude", "hysteresis"}, the reference at 0, over `duration` sampled at
  //! `sample_time`, cut where |y| > divergence_limit; with the bounds set, under protocol 2.
  //! Counts as an experiment. Throws std::invalid_argument for a peer that runs no relay tests
  //! (runs_relay_tests) or settings ExperimentSettings::validate refuses.
  StepResponse run_relay_test(double relay_amplitude, double hysteresis, double duration,
                              double sample_time, double divergence_limit);
  //! The peer's hello names "relay" among its "experiments" (protocol 2 only).
  bool runs_relay_tests() const;
  //! Protocol 2: later requests carry these bounds and the peer stops there (the reply says
  //! "aborted"). Protocol 1: ignored; the tuner marks an experiment past a bound unsafe.
  void set_abort_limits(const SafetyLimits& limits) override { abort_limits_ = limits; }
  //! The version the peer's hello chose (1 or 2).
  int protocol() const;
  const ExperimentSettings& settings() const override { return settings_; }
  const PidSettings& controller() const override { return controller_; }
  std::string describe() const override;

  //! The name from the peer's hello ("" if it gave none).
  const std::string& peer_name() const;
  //! The peer's process id, or -1 once it has been stopped.
  int pid() const;
  //! False after a fatal failure or close().
  bool running() const;
  //! Every transcript line so far (the same JSON lines as the log file), if keep_transcript.
  const std::vector<std::string>& transcript() const;
  //! Says bye and stops the peer now (as the destructor does); later run() calls throw.
  void close() noexcept;
  //! The gains the last word (bye) leaves the plant on: the best safe gains seen so far. Throws
  //! std::invalid_argument for non-finite gains or n <= 0.
  void set_safe_gains(const PidGains& gains);
  const PidGains& safe_gains() const;

 private:
  struct Peer;
  //! run(gains) under `settings`, the environment's own settings kept whatever happens.
  StepResponse run_under(const ExperimentSettings& settings, const PidGains& gains);
  ProcessOptions options_;
  PidSettings controller_;
  ExperimentSettings settings_;
  std::optional<SafetyLimits> abort_limits_;
  std::unique_ptr<Peer> peer_;
};

}  // namespace uslc
