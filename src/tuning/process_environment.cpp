#include "uslc/tuning/process_environment.hpp"

#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <climits>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <limits>
#include <nlohmann/json.hpp>
#include <optional>
#include <stdexcept>
#include <thread>

#include "uslc/io/json_bounded.hpp"
#include "uslc/support/shown_input.hpp"

extern char** environ;

namespace uslc {
namespace {

using Clock = std::chrono::steady_clock;
using nlohmann::json;

//! The command line as shown in messages: arguments joined by spaces, long ones shortened.
std::string command_text(const std::vector<std::string>& argv) {
  std::string text;
  for (const std::string& a : argv) {
    if (!text.empty()) text += ' ';
    text += a;
  }
  if (text.size() > 160) text = text.substr(0, 157) + "...";
  return text;
}

//! A line as shown in messages: its start, control characters replaced, in quotes.
std::string quote(std::string_view line) {
  return std::string(1, '\'').append(shown_input(line)).append(1, '\'');
}

std::string describe_status(int status) {
  if (WIFEXITED(status)) return "exited with status " + std::to_string(WEXITSTATUS(status));
  if (WIFSIGNALED(status)) {
    const int sig = WTERMSIG(status);
    const char* name = strsignal(sig);
    return "was killed by signal " + std::to_string(sig) + (name ? std::string(" (") + name + ")" : "");
  }
  return "stopped with wait status " + std::to_string(status);
}

int milliseconds_until(Clock::time_point deadline) {
  const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(deadline - Clock::now());
  if (left.count() <= 0) return 0;
  return static_cast<int>(std::min<long long>(left.count() + 1, INT_MAX));
}

Clock::time_point deadline_after(double seconds) {
  const double capped = std::min(seconds, 1e7);  // ~4 months: "no limit" without overflow
  return Clock::now() + std::chrono::duration_cast<Clock::duration>(
                            std::chrono::duration<double>(capped));
}

const char* mode_name(ControllerMode mode) {
  return mode == ControllerMode::discrete ? "discrete" : "continuous";
}

const char* anti_windup_name(AntiWindup a) {
  switch (a) {
    case AntiWindup::none: return "none";
    case AntiWindup::clamping: return "clamping";
    case AntiWindup::back_calculation: return "back_calculation";
  }
  return "clamping";
}

//! A protocol violation in a reply (reported with the quoted line).
struct BadReply {
  std::string what;
};

//! A numeric array of the reply; null entries become NaN where allowed.
std::vector<double> numbers(const json& reply, const char* key, bool allow_null) {
  const auto it = reply.find(key);
  if (it == reply.end()) throw BadReply{std::string("no \"") + key + "\" array"};
  if (!it->is_array()) throw BadReply{std::string("\"") + key + "\" is not an array"};
  std::vector<double> v;
  v.reserve(it->size());
  for (const json& x : *it) {
    if (x.is_number()) {
      v.push_back(x.get<double>());
    } else if (x.is_null() && allow_null) {
      v.push_back(std::numeric_limits<double>::quiet_NaN());
    } else {
      throw BadReply{std::string("\"") + key + "\"[" + std::to_string(v.size()) + "] is " +
                     (x.is_null() ? "null" : "not a number")};
    }
  }
  return v;
}

//! Whether a protocol 2 reply says it stopped at a bound; one that says so must end past one.
bool claims_abort(const json& reply, const StepResponse& r, const SafetyLimits& limits) {
  const auto a = reply.find("aborted");
  if (a == reply.end()) return false;
  if (!a->is_boolean()) throw BadReply{"\"aborted\" is not a boolean"};
  if (!a->get<bool>()) return false;
  if (!ends_past_a_bound(r, limits))
    throw BadReply{"it says \"aborted\", but its last " + std::to_string(limits.persistence) +
                   " samples do not lie past a bound (y in [" + shown_number(limits.y_min) + ", " +
                   shown_number(limits.y_max) + "], |u| <= " + shown_number(limits.max_abs_u) +
                   "): the peer lied"};
  return true;
}

//! The longest hello reply line [bytes]: a name and a version.
constexpr std::size_t kHelloBytes = 65536;

//! Samples of an experiment's window: one per sample time, both ends included.
//! The longest reply line for `samples` samples: 64 bytes per number of t, y and u (a double
//! takes at most 24, plus separators and spaces) and 64 KiB for the rest; never above
//! max_line_bytes.
std::size_t reply_bytes_for(std::size_t samples, const ProcessOptions& o) {
  const double bytes = 65536.0 + 3.0 * 64.0 * static_cast<double>(samples);
  return bytes >= static_cast<double>(o.max_line_bytes) ? o.max_line_bytes
                                                        : static_cast<std::size_t>(bytes);
}

}  // namespace

void ProcessOptions::validate() const {
  if (argv.empty() || argv.front().empty())
    throw std::invalid_argument("plant process: no program given (argv is empty)");
  auto positive = [](double v, const char* name) {
    if (!(v > 0.0) || std::isnan(v))
      throw std::invalid_argument(std::string("plant process: ") + name + " must be > 0, got " +
                                  shown_number(v));
  };
  positive(timeout, "timeout");
  positive(startup_timeout, "startup timeout");
  positive(exit_timeout, "exit timeout");
  if (first_id < 1)
    throw std::invalid_argument("plant process: the first experiment id must be >= 1, got " +
                                std::to_string(first_id));
  if (max_line_bytes < 1024)
    throw std::invalid_argument("plant process: max line bytes must be at least 1024, got " +
                                std::to_string(max_line_bytes));
}

// ---------------------------------------------------------------------------------------------
// The peer: the child process, its pipes and the transcript.

struct ProcessEnvironment::Peer {
  const ProcessOptions& options;
  std::string command;
  pid_t pid = -1;
  int to_child = -1;    // our end of the peer's stdin
  int from_child = -1;  // our end of the peer's stdout
  std::string buffer;   // bytes read but not yet split into lines
  std::size_t scanned = 0;
  std::ofstream log;
  std::vector<std::string> lines;
  Clock::time_point start = Clock::now();
  std::string name;
  bool relay = false;  //!< the hello's "experiments" name "relay" (protocol 2)
  int protocol = kPlantProtocolMinVersion;  // what the peer's hello chose
  std::string failure;  // set once the peer is gone for good
  PidGains safe_gains;  // what the last word (bye) leaves the plant on

  explicit Peer(const ProcessOptions& o) : options(o), command(command_text(o.argv)) {}
  ~Peer() { stop(true); }

  [[noreturn]] void fail(const std::string& message) {
    failure = message;
    record_event("error", message);
    last_word();
    kill_child();
    throw std::runtime_error(message);
  }

  std::string bye_line() const {
    const PidGains& g = safe_gains;
    return json{{"type", "bye"}, {"gains", {{"kp", g.kp}, {"ki", g.ki}, {"kd", g.kd}, {"n", g.n}}}}.dump();
  }

  //! A peer still alive (hung, out of step, or interrupted) is told the safe gains before it is
  //! stopped: bye, its stdin closed, then exit_timeout for it to read them and exit. Its output
  //! meanwhile is read and dropped, so it cannot block on a full pipe.
  void last_word() noexcept {
    if (pid < 0 || to_child < 0) return;
    try {
      record_sent(bye_line());
      bool timed_out = false;
      write_line(bye_line(), deadline_after(std::min(options.exit_timeout, 1.0)), timed_out);
    } catch (...) {
    }
    ::close(to_child);
    to_child = -1;
    const Clock::time_point deadline = deadline_after(options.exit_timeout);
    char chunk[1 << 16];
    while (pid >= 0 && Clock::now() < deadline) {
      if (wait_exit(0.0)) return;
      if (from_child < 0) {
        std::this_thread::sleep_for(std::chrono::milliseconds(2));
        continue;
      }
      pollfd p{from_child, POLLIN, 0};
      if (::poll(&p, 1, 10) > 0 && ::read(from_child, chunk, sizeof chunk) == 0) {
        ::close(from_child);
        from_child = -1;
      }
    }
  }

  std::string prefix() const { return "plant process '" + command + "'"; }

  // --- transcript ---------------------------------------------------------------------------

  void record(std::string line) {
    if (log.is_open()) {
      log << line << '\n';
      log.flush();
    }
    if (options.keep_transcript) lines.push_back(std::move(line));
  }
  std::string stamp() const {
    char buffer[48];
    std::snprintf(buffer, sizeof buffer, "{\"t\":%.6f,",
                  std::chrono::duration<double>(Clock::now() - start).count());
    return buffer;
  }
  void record_sent(const std::string& line) { record(stamp() + "\"sent\":" + line + "}"); }
  void record_received(const std::string& line) {
    record(stamp() + "\"received\":" + line + "}");
  }
  void record_invalid(const std::string& line) {
    record(stamp() + "\"received_invalid\":" +
           json(line).dump(-1, ' ', false, json::error_handler_t::replace) + "}");
  }
  void record_event(const char* kind, const std::string& text) {
    record(stamp() + "\"" + kind + "\":" +
           json(text).dump(-1, ' ', false, json::error_handler_t::replace) + "}");
  }

  // --- process ------------------------------------------------------------------------------

  void spawn() {
    if (!options.log.empty()) {
      log.open(options.log, std::ios::out | (options.append_log ? std::ios::app : std::ios::trunc));
      if (!log) {
        throw std::runtime_error("cannot open the transcript log '" + options.log.string() +
                                 "': " + std::strerror(errno));
      }
    }
    int in[2] = {-1, -1}, out[2] = {-1, -1};
    if (pipe2(in, O_CLOEXEC) != 0 || pipe2(out, O_CLOEXEC) != 0) {
      const int err = errno;
      for (int fd : {in[0], in[1], out[0], out[1]})
        if (fd >= 0) ::close(fd);
      throw std::runtime_error("cannot create pipes for " + prefix() + ": " + std::strerror(err));
    }
    int err_fd = -1;
    if (!options.stderr_log.empty()) {
      err_fd = ::open(options.stderr_log.c_str(), O_WRONLY | O_CREAT | O_APPEND | O_CLOEXEC, 0644);
      if (err_fd < 0) {
        const int err = errno;
        for (int fd : {in[0], in[1], out[0], out[1]}) ::close(fd);
        throw std::runtime_error("cannot open the stderr log '" + options.stderr_log.string() +
                                 "': " + std::strerror(err));
      }
    }
    posix_spawn_file_actions_t actions;
    posix_spawn_file_actions_init(&actions);
    posix_spawn_file_actions_adddup2(&actions, in[0], STDIN_FILENO);
    posix_spawn_file_actions_adddup2(&actions, out[1], STDOUT_FILENO);
    if (err_fd >= 0) posix_spawn_file_actions_adddup2(&actions, err_fd, STDERR_FILENO);
    // The child starts with SIGPIPE at its default and no signal blocked, whatever the parent
    // (an ignored signal would otherwise stay ignored across exec).
    posix_spawnattr_t attr;
    posix_spawnattr_init(&attr);
    sigset_t defaults, none;
    sigemptyset(&defaults);
    sigaddset(&defaults, SIGPIPE);
    sigemptyset(&none);
    posix_spawnattr_setsigdefault(&attr, &defaults);
    posix_spawnattr_setsigmask(&attr, &none);
    // Its own process group: a Ctrl-C at the terminal reaches uslc alone, which then gives the
    // peer its last word (the safe gains) instead of the peer dying mid-experiment.
    posix_spawnattr_setpgroup(&attr, 0);
    posix_spawnattr_setflags(&attr, POSIX_SPAWN_SETSIGDEF | POSIX_SPAWN_SETSIGMASK | POSIX_SPAWN_SETPGROUP);
    std::vector<char*> args;
    for (const std::string& a : options.argv) args.push_back(const_cast<char*>(a.c_str()));
    args.push_back(nullptr);
    const int rc = posix_spawnp(&pid, args[0], &actions, &attr, args.data(), environ);
    posix_spawn_file_actions_destroy(&actions);
    posix_spawnattr_destroy(&attr);
    ::close(in[0]);
    ::close(out[1]);
    if (err_fd >= 0) ::close(err_fd);
    if (rc != 0) {
      pid = -1;
      ::close(in[1]);
      ::close(out[0]);
      const std::string message =
          "cannot start plant process '" + command + "': " + std::strerror(rc);
      record_event("error", message);
      failure = message;
      throw std::runtime_error(message);
    }
    to_child = in[1];
    from_child = out[0];
    fcntl(to_child, F_SETFL, fcntl(to_child, F_GETFL) | O_NONBLOCK);
    fcntl(from_child, F_SETFL, fcntl(from_child, F_GETFL) | O_NONBLOCK);
    json started = {{"argv", options.argv}, {"pid", pid}};
    record(stamp() + "\"started\":" + started.dump(-1, ' ', false, json::error_handler_t::replace) +
           "}");
  }

  //! Reaps the child if it exits within `seconds`; returns its wait status.
  std::optional<int> wait_exit(double seconds) {
    if (pid < 0) return std::nullopt;
    const Clock::time_point deadline = deadline_after(seconds);
    for (;;) {
      int status = 0;
      const pid_t r = waitpid(pid, &status, WNOHANG);
      if (r == pid) {
        pid = -1;
        record_event("exit", describe_status(status));
        return status;
      }
      if (r < 0 && errno != EINTR) {  // not our child any more (reaped elsewhere)
        pid = -1;
        return std::nullopt;
      }
      if (Clock::now() >= deadline) return std::nullopt;
      std::this_thread::sleep_for(std::chrono::milliseconds(2));
    }
  }

  void close_pipes() {
    if (to_child >= 0) ::close(to_child);
    if (from_child >= 0) ::close(from_child);
    to_child = from_child = -1;
  }

  //! SIGTERM, a wait of exit_timeout, SIGKILL: for a peer that is out of step or hung.
  void kill_child() {
    close_pipes();
    if (pid < 0) return;
    ::kill(pid, SIGTERM);
    if (wait_exit(options.exit_timeout)) return;
    ::kill(pid, SIGKILL);
    wait_exit(1e7);
  }

  //! The orderly end: bye, stdin closed, a wait, then kill_child().
  void stop(bool say_bye) noexcept {
    try {
      if (pid >= 0 && to_child >= 0 && say_bye && failure.empty()) {
        try {
          send(bye_line(), deadline_after(std::min(options.exit_timeout, 1.0)));
        } catch (const std::exception&) {
          // the peer is gone already: its exit status is collected below
        }
      }
      if (to_child >= 0) ::close(to_child);
      to_child = -1;
      if (pid >= 0 && !wait_exit(options.exit_timeout)) kill_child();
      close_pipes();
    } catch (...) {
    }
    if (failure.empty()) failure = "the plant process was closed";
  }

  // --- lines --------------------------------------------------------------------------------

  //! Writes one line; never raises SIGPIPE. Returns false if the peer closed its stdin.
  bool write_line(const std::string& line, Clock::time_point deadline, bool& timed_out) {
    timed_out = false;
    const std::string data = line + '\n';
    sigset_t pipe_set, old_mask, pending;
    sigemptyset(&pipe_set);
    sigaddset(&pipe_set, SIGPIPE);
    pthread_sigmask(SIG_BLOCK, &pipe_set, &old_mask);
    sigpending(&pending);
    const bool was_pending = sigismember(&pending, SIGPIPE) == 1;
    std::size_t done = 0;
    bool ok = true;
    while (done < data.size()) {
      const ssize_t n = ::write(to_child, data.data() + done, data.size() - done);
      if (n > 0) {
        done += static_cast<std::size_t>(n);
        continue;
      }
      if (n < 0 && errno == EINTR) continue;
      if (n < 0 && (errno == EAGAIN || errno == EWOULDBLOCK)) {
        pollfd p{to_child, POLLOUT, 0};
        const int ms = milliseconds_until(deadline);
        if (ms == 0) {
          timed_out = true;
          ok = false;
          break;
        }
        if (::poll(&p, 1, ms) < 0 && errno != EINTR) {
          ok = false;
          break;
        }
        continue;
      }
      ok = false;  // EPIPE or another error: the peer cannot read any more
      break;
    }
    if (!ok && !was_pending) {
      sigpending(&pending);
      if (sigismember(&pending, SIGPIPE) == 1) {
        const timespec zero{0, 0};
        sigtimedwait(&pipe_set, nullptr, &zero);
      }
    }
    pthread_sigmask(SIG_SETMASK, &old_mask, nullptr);
    return ok;
  }

  //! Sends and records one line; throws std::runtime_error if it cannot be written.
  void send(const std::string& line, Clock::time_point deadline, const std::string& what = "") {
    record_sent(line);
    bool timed_out = false;
    if (write_line(line, deadline, timed_out)) return;
    if (what.empty()) throw std::runtime_error(prefix() + " does not read its input");
    if (timed_out) fail(prefix() + " did not read " + what + " in time (timeout)");
    peer_gone(what);
  }

  //! EOF or a closed stdin: the peer exited (or closed its stdout) before answering `what`.
  [[noreturn]] void peer_gone(const std::string& what) {
    close_pipes();
    const std::optional<int> status = wait_exit(std::max(options.exit_timeout, 0.5));
    if (status) fail(prefix() + " " + describe_status(*status) + " before answering " + what);
    fail(prefix() + " closed its output before answering " + what);
  }

  //! A line beyond the limit: its start goes to the transcript and the message.
  [[noreturn]] void too_long(const std::string& what, std::size_t limit) {
    record_invalid(buffer.substr(0, 4096));
    fail(prefix() + " sent a line longer than " + std::to_string(limit) +
         " bytes while answering " + what + ": " + quote(buffer));
  }

  //! The next non-empty line (without its newline), waiting until the deadline; a line longer
  //! than `limit` bytes (at most max_line_bytes) is refused as soon as that many are read.
  std::string read_line(Clock::time_point deadline, double timeout, const std::string& what,
                        std::size_t limit) {
    limit = std::min(limit, options.max_line_bytes);
    char chunk[1 << 16];
    for (;;) {
      const std::size_t nl = buffer.find('\n', scanned);
      if (nl != std::string::npos) {
        if (nl > limit) too_long(what, limit);
        std::string line = buffer.substr(0, nl);
        buffer.erase(0, nl + 1);
        scanned = 0;
        if (!line.empty() && line.back() == '\r') line.pop_back();
        if (line.find_first_not_of(" \t") == std::string::npos) continue;  // blank line
        return line;
      }
      scanned = buffer.size();
      if (buffer.size() > limit) too_long(what, limit);
      const int ms = milliseconds_until(deadline);
      if (ms == 0) {
        fail(prefix() + " did not answer " + what + " within " + shown_number(timeout) +
             " s (timeout); stopped it");
      }
      pollfd p{from_child, POLLIN, 0};
      const int ready = ::poll(&p, 1, std::min(ms, 100));
      if (options.stop_requested && options.stop_requested())
        fail(prefix() + " was interrupted while waiting for the answer to " + what);
      if (ready < 0) {
        if (errno == EINTR) continue;
        fail(prefix() + ": poll failed while waiting for the answer to " + what + ": " +
             std::strerror(errno));
      }
      if (ready == 0) continue;  // the deadline check above reports it
      const ssize_t n = ::read(from_child, chunk, sizeof chunk);
      if (n > 0) {
        buffer.append(chunk, static_cast<std::size_t>(n));
      } else if (n == 0) {
        if (!buffer.empty()) record_invalid(buffer.substr(0, 4096));
        peer_gone(what);
      } else if (errno != EINTR && errno != EAGAIN && errno != EWOULDBLOCK) {
        fail(prefix() + ": read failed while waiting for the answer to " + what + ": " +
             std::strerror(errno));
      }
    }
  }

  //! Reads one reply and parses it; records it either way. Throws on garbage.
  json read_reply(Clock::time_point deadline, double timeout, const std::string& what,
                  std::size_t limit = std::numeric_limits<std::size_t>::max()) {
    const std::string line = read_line(deadline, timeout, what, limit);
    json reply;
    try {
      reply = parse_json_bounded(line);
    } catch (const JsonTooDeep& e) {
      record_invalid(line);
      fail(prefix() + " answered " + what + " with " + e.what() + ": " + quote(line));
    } catch (const json::exception&) {
      record_invalid(line);
      fail(prefix() + " answered " + what + " with a line that is not JSON: " + quote(line));
    }
    record_received(line);
    if (!reply.is_object() || !reply.contains("type") || !reply["type"].is_string()) {
      fail(prefix() + " answered " + what + " with JSON that is not a message (no \"type\"): " +
           quote(line));
    }
    return reply;
  }

  [[noreturn]] void bad_reply(const std::string& what, const std::string& problem,
                              const json& reply) {
    fail(prefix() + " sent an invalid reply to " + what + ": " + problem + ": " +
         quote(reply.dump(-1, ' ', false, json::error_handler_t::replace)));
  }

  void handshake() {
    const std::string what = "hello";
    const Clock::time_point deadline = deadline_after(options.startup_timeout);
    // "protocol" stays the version a protocol 1 peer checks; "max_protocol" offers more.
    send(json{{"type", "hello"}, {"protocol", kPlantProtocolMinVersion}, {"max_protocol", kPlantProtocolVersion}}
             .dump(),
         deadline, what);
    const json reply = read_reply(deadline, options.startup_timeout, what, kHelloBytes);
    const std::string type = reply["type"].get<std::string>();
    if (type == "error") {
      const auto m = reply.find("message");
      fail(prefix() + " refused the handshake: " +
           shown_input(m != reply.end() && m->is_string()
                           ? m->get<std::string>()
                           : reply.dump(-1, ' ', false, json::error_handler_t::replace)));
    }
    if (type != "hello") bad_reply(what, "expected a message of type \"hello\"", reply);
    const auto version = reply.find("protocol");
    if (version == reply.end() || !version->is_number_integer())
      bad_reply(what, "no integer \"protocol\"", reply);
    const long long v = version->get<long long>();
    if (v < kPlantProtocolMinVersion || v > kPlantProtocolVersion) {
      fail(prefix() + " speaks protocol " + std::to_string(v) + ", uslc speaks protocols " +
           std::to_string(kPlantProtocolMinVersion) + " to " + std::to_string(kPlantProtocolVersion));
    }
    protocol = static_cast<int>(v);
    const auto n = reply.find("name");
    if (n != reply.end()) {
      if (!n->is_string()) bad_reply(what, "\"name\" is not a string", reply);
      name = n->get<std::string>();
    }
    // Protocol 2's optional experiment types: only a peer that names "relay" gets relay tests
    // (one that does not know them would run a PID step with the request's gains instead).
    const auto types = reply.find("experiments");
    if (types != reply.end()) {
      if (!types->is_array()) bad_reply(what, "\"experiments\" is not an array", reply);
      for (const json& t : *types) relay = relay || (protocol >= 2 && t == "relay");
    }
    if (protocol < 2 && options.warn)
      options.warn(prefix() + " speaks protocol 1: it cannot stop an experiment at a safety bound; "
                   "one that runs past a bound is marked unsafe afterwards");
  }
};

// ---------------------------------------------------------------------------------------------

ProcessEnvironment::ProcessEnvironment(ProcessOptions options, PidSettings controller,
                                       ExperimentSettings settings)
    : options_(std::move(options)), controller_(controller), settings_(settings) {
  options_.validate();
  controller_.validate();
  settings_.validate();
  peer_ = std::make_unique<Peer>(options_);
  peer_->safe_gains = controller_.gains;
  peer_->spawn();
  peer_->handshake();
}

ProcessEnvironment::~ProcessEnvironment() = default;

void ProcessEnvironment::close() noexcept { peer_->stop(true); }

void ProcessEnvironment::set_safe_gains(const PidGains& gains) {
  for (double g : {gains.kp, gains.ki, gains.kd, gains.n})
    if (!std::isfinite(g))
      throw std::invalid_argument("process environment: safe gains must be finite, got " + shown_number(g));
  if (!(gains.n > 0.0))
    throw std::invalid_argument("process environment: safe gains need n > 0, got " + shown_number(gains.n));
  peer_->safe_gains = gains;
}

const PidGains& ProcessEnvironment::safe_gains() const { return peer_->safe_gains; }

const std::string& ProcessEnvironment::peer_name() const { return peer_->name; }
int ProcessEnvironment::protocol() const { return peer_->protocol; }
int ProcessEnvironment::pid() const { return peer_->pid; }
bool ProcessEnvironment::running() const { return peer_->failure.empty() && peer_->pid >= 0; }
const std::vector<std::string>& ProcessEnvironment::transcript() const { return peer_->lines; }

std::string ProcessEnvironment::describe() const {
  std::string text = "process '" + peer_->command + "'";
  if (!peer_->name.empty()) text += " (" + peer_->name + ")";
  return text;
}

json abort_bounds(const SafetyLimits& l) {
  // inf goes out as null: unbounded
  return {{"y_min", l.y_min}, {"y_max", l.y_max}, {"max_abs_u", l.max_abs_u}, {"persistence", l.persistence}};
}

json experiment_request(int id, const PidGains& gains, const ExperimentSettings& s,
                        const PidSettings& c) {
  json request = {
      {"type", "experiment"},
      {"id", id},
      {"gains", {{"kp", gains.kp}, {"ki", gains.ki}, {"kd", gains.kd}, {"n", gains.n}}},
      {"settings",
       {{"amplitude", s.amplitude},
        {"t0", s.t0},
        {"duration", s.duration},
        {"sample_time", s.sample_time},
        {"mode", mode_name(s.mode)},
        {"open_loop", s.open_loop},
        {"noise_std", s.noise_std},
        {"noise_seed", s.noise_seed + static_cast<std::uint64_t>(id - 1)},
        {"disturbance", s.disturbance},
        {"disturbance_time", s.disturbance_time},  // inf goes out as null: never
        {"actuator_min", s.actuator_min},
        {"actuator_max", s.actuator_max},
        {"divergence_limit", s.divergence_limit},
        {"tolerance", {{"absolute", s.tolerance.absolute}, {"relative", s.tolerance.relative}}}}},
      {"controller",
       {{"u_min", c.u_min},
        {"u_max", c.u_max},
        {"setpoint_weight_p", c.setpoint_weight_p},
        {"setpoint_weight_d", c.setpoint_weight_d},
        {"anti_windup", anti_windup_name(c.anti_windup)},
        {"tracking_gain", c.tracking_gain}}}};
  // Only in a relay test's request: every other request stays as it was.
  if (s.relay_amplitude > 0.0)
    request["settings"]["relay"] = {{"amplitude", s.relay_amplitude},
                                    {"hysteresis", s.relay_hysteresis}};
  return request;
}

StepResponse ProcessEnvironment::run(const PidGains& gains) {
  Peer& peer = *peer_;
  const int id = options_.first_id + experiments_++;
  const std::string what = "experiment " + std::to_string(id);
  if (!peer.failure.empty())
    throw std::runtime_error(peer.prefix() + " cannot run " + what + ": " + peer.failure);
  for (double g : {gains.kp, gains.ki, gains.kd, gains.n}) {
    if (!std::isfinite(g))
      throw std::invalid_argument(peer.prefix() + ": " + what + ": gains must be finite, got " +
                                  shown_number(g));
  }
  const ExperimentSettings& s = settings_;
  json request = experiment_request(id, gains, settings_, controller_);
  // Protocol 2: the bounds at which the peer stops, and the gains it falls back on there.
  const SafetyLimits* bounds = peer.protocol >= 2 && abort_limits_ ? &*abort_limits_ : nullptr;
  if (bounds) {
    const PidGains& g = peer.safe_gains;
    request["safety"] = abort_bounds(*bounds);
    request["safety"]["safe_gains"] = {{"kp", g.kp}, {"ki", g.ki}, {"kd", g.kd}, {"n", g.n}};
  }
  const Clock::time_point deadline = deadline_after(options_.timeout);
  peer.send(request.dump(), deadline, what);
  // At most one sample per requested sample time: a longer line is refused while it is read.
  const std::string line =
      peer.read_line(deadline, options_.timeout, what, reply_bytes_for(requested_samples(s), options_));
  ExperimentReply reply = parse_experiment_reply(line, id, s, bounds);
  if (reply.kind == ExperimentReply::Kind::not_json) {
    peer.record_invalid(line);
    peer.fail(peer.prefix() + " answered " + what + " with a line that is not JSON: " + quote(line));
  }
  peer.record_received(line);
  switch (reply.kind) {
    case ExperimentReply::Kind::response:
      return std::move(reply.response);
    case ExperimentReply::Kind::peer_error:
      throw std::runtime_error(peer.prefix() + " reported an error for " + what + ": " +
                               shown_input(reply.problem));
    case ExperimentReply::Kind::not_message:
      peer.fail(peer.prefix() + " answered " + what +
                " with JSON that is not a message (no \"type\"): " + quote(line));
    default:
      peer.fail(peer.prefix() + " sent an invalid reply to " + what + ": " + reply.problem + ": " +
                quote(line));
  }
}

StepResponse ProcessEnvironment::run_relay_test(double relay_amplitude, double hysteresis,
                                               double duration, double sample_time,
                                               double divergence_limit) {
  if (!peer_->relay)
    throw std::invalid_argument(peer_->prefix() + " runs no relay tests (its hello names no "
                                "\"relay\" among its \"experiments\")");
  ExperimentSettings test = settings_;
  test.open_loop = false;
  test.amplitude = 0.0;
  test.relay_amplitude = relay_amplitude;
  test.relay_hysteresis = hysteresis;
  test.duration = duration;
  test.sample_time = sample_time;
  test.divergence_limit = divergence_limit;
  test.validate();
  if (!(relay_amplitude > 0.0))
    throw std::invalid_argument("relay test: the relay amplitude must be > 0, got " +
                                shown_number(relay_amplitude));
  return run_under(test, controller_.gains);  // the gains go along, unused: the request's shape
}

bool ProcessEnvironment::runs_relay_tests() const { return peer_->relay; }

StepResponse ProcessEnvironment::run_under(const ExperimentSettings& settings,
                                           const PidGains& gains) {
  const ExperimentSettings kept = settings_;
  settings_ = settings;
  try {
    StepResponse r = run(gains);
    settings_ = kept;
    return r;
  } catch (...) {
    settings_ = kept;
    throw;
  }
}

StepResponse ProcessEnvironment::run_window(const PidGains& gains, double duration) {
  ExperimentSettings longer = settings_;
  longer.duration = duration;
  return run_under(longer, gains);
}

StepResponse ProcessEnvironment::run_open_loop_step(double amplitude, double duration,
                                                   double sample_time) {
  if (!std::isfinite(amplitude) || amplitude == 0.0)
    throw std::invalid_argument("open-loop step: the amplitude must be finite and not 0, got " +
                                shown_number(amplitude));
  if (!(duration > settings_.t0) || !std::isfinite(duration))
    throw std::invalid_argument("open-loop step: the duration must be finite and after t0, got " +
                                shown_number(duration));
  if (!std::isfinite(sample_time) || sample_time < 0.0)
    throw std::invalid_argument("open-loop step: the sample time must be finite and >= 0, got " +
                                shown_number(sample_time));
  ExperimentSettings step = settings_;
  step.open_loop = true;
  step.amplitude = amplitude;
  step.duration = duration;
  if (sample_time > 0.0) step.sample_time = sample_time;
  return run_under(step, controller_.gains);  // the gains go along, unused: the request's shape
}

ExperimentReply parse_experiment_reply(std::string_view line, int id, const ExperimentSettings& s,
                                       const SafetyLimits* abort_limits) {
  using Kind = ExperimentReply::Kind;
  ExperimentReply result;
  json reply;
  try {
    reply = parse_json_bounded(line);
  } catch (const JsonTooDeep& e) {
    return {Kind::invalid, e.what(), {}};
  } catch (const json::exception&) {
    return {Kind::not_json, {}, {}};
  }
  if (!reply.is_object() || !reply.contains("type") || !reply["type"].is_string())
    return {Kind::not_message, {}, {}};
  const std::string type = reply["type"].get<std::string>();
  const auto id_it = reply.find("id");
  if (id_it != reply.end() && !(id_it->is_number_integer() && id_it->get<long long>() == id))
    return {Kind::invalid, "id " + id_it->dump() + " does not match " + std::to_string(id), {}};
  if (type == "error") {
    const auto m = reply.find("message");
    return {Kind::peer_error, m != reply.end() && m->is_string() ? m->get<std::string>() : "(no message)", {}};
  }
  if (type != "response")
    return {Kind::invalid, "unexpected message type \"" + shown_input(type) + "\"", {}};
  if (id_it == reply.end()) return {Kind::invalid, "no \"id\"", {}};

  StepResponse& out = result.response;
  try {
    out.t = numbers(reply, "t", false);
    out.y = numbers(reply, "y", true);
    out.u = numbers(reply, "u", true);
    if (const auto d = reply.find("diverged"); d != reply.end()) {
      if (!d->is_boolean()) throw BadReply{"\"diverged\" is not a boolean"};
      out.diverged = d->get<bool>();
    }
    complete_external_response(out, s);
    if (abort_limits) out.aborted = claims_abort(reply, out, *abort_limits);
  } catch (const BadReply& bad) {
    return {Kind::invalid, bad.what, {}};
  } catch (const std::invalid_argument& bad) {
    return {Kind::invalid, bad.what(), {}};
  }
  result.kind = Kind::response;
  return result;
}

}  // namespace uslc
