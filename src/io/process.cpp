#include "uslc/io/process.hpp"

#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cmath>
#include <cstring>
#include <stdexcept>

extern char** environ;

namespace uslc {
namespace {

using Clock = std::chrono::steady_clock;

//! A pipe's two ends, closed when it goes out of scope.
struct Pipe {
  int fd[2] = {-1, -1};
  Pipe() {
    if (::pipe2(fd, O_CLOEXEC) != 0)
      throw std::runtime_error(std::string("cannot create a pipe: ") + std::strerror(errno));
  }
  ~Pipe() { close_both(); }
  void close_end(int i) {
    if (fd[i] >= 0) ::close(fd[i]);
    fd[i] = -1;
  }
  void close_both() { close_end(0), close_end(1); }
};

//! Blocks SIGPIPE in this thread while alive; a SIGPIPE raised meanwhile is consumed.
class SigpipeBlocked {
 public:
  SigpipeBlocked() {
    sigemptyset(&set_);
    sigaddset(&set_, SIGPIPE);
    pthread_sigmask(SIG_BLOCK, &set_, &old_);
    sigset_t pending;
    sigpending(&pending);
    was_pending_ = sigismember(&pending, SIGPIPE) == 1;
  }
  ~SigpipeBlocked() {
    sigset_t pending;
    sigpending(&pending);
    if (!was_pending_ && sigismember(&pending, SIGPIPE) == 1) {
      const timespec zero{0, 0};
      sigtimedwait(&set_, nullptr, &zero);
    }
    pthread_sigmask(SIG_SETMASK, &old_, nullptr);
  }

 private:
  sigset_t set_, old_;
  bool was_pending_ = false;
};

std::string program_text(const std::vector<std::string>& argv) {
  std::string text = argv.empty() ? std::string() : argv.front();
  return text.size() > 80 ? text.substr(0, 77) + "..." : text;
}

}  // namespace

bool ProgramResult::succeeded() const {
  return !timed_out && WIFEXITED(wait_status) && WEXITSTATUS(wait_status) == 0;
}

std::string ProgramResult::describe() const {
  if (timed_out) return "timed out";
  if (WIFEXITED(wait_status))
    return "exited with status " + std::to_string(WEXITSTATUS(wait_status));
  if (WIFSIGNALED(wait_status)) {
    const int sig = WTERMSIG(wait_status);
    const char* name = strsignal(sig);
    return "was killed by signal " + std::to_string(sig) +
           (name ? std::string(" (") + name + ")" : std::string());
  }
  return "ended with wait status " + std::to_string(wait_status);
}

ProgramResult run_program(const ProgramRun& run) {
  if (run.argv.empty() || run.argv.front().empty())
    throw std::invalid_argument("run_program: no program given");
  if (!(run.timeout >= 0.0) || std::isinf(run.timeout))
    throw std::invalid_argument("run_program: timeout must be >= 0 and finite");
  Pipe in, out, err;
  posix_spawn_file_actions_t actions;
  posix_spawn_file_actions_init(&actions);
  posix_spawn_file_actions_adddup2(&actions, in.fd[0], STDIN_FILENO);
  const auto route = [&](ProgramOutput to, Pipe& pipe, int target) {
    if (to == ProgramOutput::capture)
      posix_spawn_file_actions_adddup2(&actions, pipe.fd[1], target);
    if (to == ProgramOutput::discard)
      posix_spawn_file_actions_addopen(&actions, target, "/dev/null", O_WRONLY, 0);
  };
  route(run.stdout_to, out, STDOUT_FILENO);
  route(run.stderr_to, err, STDERR_FILENO);
  if (!run.working_directory.empty())
    posix_spawn_file_actions_addchdir_np(&actions, run.working_directory.c_str());
  posix_spawnattr_t attr;
  posix_spawnattr_init(&attr);
  sigset_t defaults, none;
  sigemptyset(&defaults);
  sigaddset(&defaults, SIGPIPE);
  sigaddset(&defaults, SIGINT);
  sigaddset(&defaults, SIGTERM);
  sigemptyset(&none);
  posix_spawnattr_setsigdefault(&attr, &defaults);
  posix_spawnattr_setsigmask(&attr, &none);
  posix_spawnattr_setflags(&attr, POSIX_SPAWN_SETSIGDEF | POSIX_SPAWN_SETSIGMASK);
  std::vector<char*> args;
  for (const std::string& a : run.argv) args.push_back(const_cast<char*>(a.c_str()));
  args.push_back(nullptr);
  pid_t pid = -1;
  const int rc = posix_spawnp(&pid, args[0], &actions, &attr, args.data(), environ);
  posix_spawn_file_actions_destroy(&actions);
  posix_spawnattr_destroy(&attr);
  if (rc != 0)
    throw std::runtime_error("cannot start '" + program_text(run.argv) + "': " + std::strerror(rc));
  in.close_end(0), out.close_end(1), err.close_end(1);
  if (run.stdout_to != ProgramOutput::capture) out.close_end(0);
  if (run.stderr_to != ProgramOutput::capture) err.close_end(0);
  if (run.input.empty()) in.close_end(1);
  for (int fd : {in.fd[1], out.fd[0], err.fd[0]})
    if (fd >= 0) fcntl(fd, F_SETFL, fcntl(fd, F_GETFL) | O_NONBLOCK);

  ProgramResult result;
  const SigpipeBlocked no_sigpipe;
  const Clock::time_point deadline = Clock::now() + std::chrono::duration_cast<Clock::duration>(
                                                        std::chrono::duration<double>(run.timeout));
  std::size_t written = 0;
  char chunk[1 << 16];
  while (in.fd[1] >= 0 || out.fd[0] >= 0 || err.fd[0] >= 0) {
    pollfd p[3];
    nfds_t n = 0;
    if (in.fd[1] >= 0) p[n++] = {in.fd[1], POLLOUT, 0};
    if (out.fd[0] >= 0) p[n++] = {out.fd[0], POLLIN, 0};
    if (err.fd[0] >= 0) p[n++] = {err.fd[0], POLLIN, 0};
    int ms = -1;
    if (run.timeout > 0.0) {
      const auto left =
          std::chrono::duration_cast<std::chrono::milliseconds>(deadline - Clock::now());
      if (left.count() <= 0) {
        result.timed_out = true;
        ::kill(pid, SIGKILL);
        break;
      }
      ms = static_cast<int>(std::min<long long>(left.count() + 1, 1 << 30));
    }
    if (::poll(p, n, ms) < 0 && errno != EINTR) break;
    for (nfds_t i = 0; i < n; ++i) {
      if (p[i].revents == 0) continue;
      if (p[i].fd == in.fd[1]) {
        const ssize_t w = ::write(in.fd[1], run.input.data() + written, run.input.size() - written);
        if (w > 0) written += static_cast<std::size_t>(w);
        if ((w < 0 && errno != EAGAIN && errno != EINTR) || written == run.input.size())
          in.close_end(1);  // done, or the program stopped reading (EPIPE)
        continue;
      }
      const bool is_out = p[i].fd == out.fd[0];
      const ssize_t r = ::read(p[i].fd, chunk, sizeof chunk);
      if (r > 0)
        (is_out ? result.out : result.err).append(chunk, static_cast<std::size_t>(r));
      else if (r == 0 || (errno != EAGAIN && errno != EINTR))
        (is_out ? out : err).close_end(0);
    }
  }
  // Outputs closed: the program is ending (or closed them and runs on: the timeout still holds).
  while (run.timeout > 0.0 && !result.timed_out) {
    const pid_t r = ::waitpid(pid, &result.wait_status, WNOHANG);
    if (r == pid) return result;
    if (r < 0 && errno != EINTR) return result;
    if (Clock::now() >= deadline)
      result.timed_out = true, ::kill(pid, SIGKILL);
    else
      ::usleep(2000);
  }
  while (::waitpid(pid, &result.wait_status, 0) < 0 && errno == EINTR) {
  }
  return result;
}

}  // namespace uslc
