#include "worker/process.h"

#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cstring>
#include <string_view>
#include <thread>

#include "util/error.h"

extern char** environ;

namespace satsplat::worker {
namespace {

using Clock = std::chrono::steady_clock;

// How often WaitFor looks whether the child has ended.
constexpr auto kReapPollInterval = std::chrono::milliseconds(10);
// Bytes read from the child's stdout per read(2).
constexpr std::size_t kReadChunkBytes = 64 * 1024;

// Signals that a parent (an MPI runtime, a shell) may have set to "ignore", which exec keeps: the child gets
// their default dispositions back.
constexpr int kSignalsToDefault[] = {SIGPIPE, SIGINT, SIGTERM, SIGHUP, SIGQUIT, SIGCHLD, SIGUSR1, SIGUSR2};

void CloseFd(int& fd) {
  if (fd >= 0) ::close(fd);
  fd = -1;
}

// Moves fd to a number >= 3 (so that dup2 onto 0, 1 or 2 in the child never meets itself), close-on-exec.
int AboveStandardFds(int fd) {
  if (fd > 2) return fd;
  const int moved = ::fcntl(fd, F_DUPFD_CLOEXEC, 3);
  ::close(fd);
  if (moved < 0) Fail("cannot duplicate a pipe descriptor: {}", std::strerror(errno));
  return moved;
}

// Our environment with `additions` set (an existing variable of the same name is replaced).
std::vector<std::string> ChildEnvironment(const std::vector<std::pair<std::string, std::string>>& additions) {
  std::vector<std::string> env;
  for (char** e = environ; e != nullptr && *e != nullptr; ++e) {
    const std::string entry(*e);
    const std::string name = entry.substr(0, entry.find('='));
    const bool replaced =
        std::any_of(additions.begin(), additions.end(), [&](const auto& kv) { return kv.first == name; });
    if (!replaced) env.push_back(entry);
  }
  for (const auto& [name, value] : additions) env.push_back(name + "=" + value);
  return env;
}

std::vector<char*> CStrings(std::vector<std::string>& strings) {
  std::vector<char*> out;
  out.reserve(strings.size() + 1);
  for (std::string& s : strings) out.push_back(s.data());
  out.push_back(nullptr);
  return out;
}

ExitStatus FromWaitStatus(int status) {
  ExitStatus e;
  if (WIFEXITED(status)) e.code = WEXITSTATUS(status);
  if (WIFSIGNALED(status)) e.signal = WTERMSIG(status);
  return e;
}

// RAII for the spawn attributes and file actions.
struct SpawnSetup {
  posix_spawn_file_actions_t actions;
  posix_spawnattr_t attr;
  SpawnSetup() {
    posix_spawn_file_actions_init(&actions);
    posix_spawnattr_init(&attr);
  }
  ~SpawnSetup() {
    posix_spawn_file_actions_destroy(&actions);
    posix_spawnattr_destroy(&attr);
  }
  SpawnSetup(const SpawnSetup&) = delete;
  SpawnSetup& operator=(const SpawnSetup&) = delete;
};

}  // namespace

std::string ExitStatus::Describe() const {
  if (signal != 0) return fmt::format("was killed by signal {} ({})", signal, ::strsignal(signal));
  return fmt::format("exited with status {}", code);
}

std::string JoinCommand(const std::vector<std::string>& argv) {
  std::string out;
  for (const std::string& a : argv) {
    if (!out.empty()) out += ' ';
    const bool plain = !a.empty() && a.find_first_of(" \t\"'\\$") == std::string::npos;
    if (plain) {
      out += a;
      continue;
    }
    out += '\'';
    for (const char ch : a) out += ch == '\'' ? std::string("'\\''") : std::string(1, ch);
    out += '\'';
  }
  return out;
}

std::vector<std::string> SplitCommand(const std::string& command) {
  std::vector<std::string> argv;
  std::string word;
  bool in_word = false;
  char quote = 0;
  for (std::size_t i = 0; i < command.size(); ++i) {
    const char ch = command[i];
    if (quote == '\'') {
      if (ch == '\'')
        quote = 0;
      else
        word += ch;
    } else if (ch == '\\' && i + 1 < command.size() &&
               (quote == 0 || std::string_view("\"\\$`").find(command[i + 1]) != std::string_view::npos)) {
      word += command[++i];
      in_word = true;
    } else if (quote == '"') {
      if (ch == '"')
        quote = 0;
      else
        word += ch;
    } else if (ch == '\'' || ch == '"') {
      quote = ch;
      in_word = true;
    } else if (ch == ' ' || ch == '\t' || ch == '\n') {
      if (in_word) argv.push_back(word);
      word.clear();
      in_word = false;
    } else {
      word += ch;
      in_word = true;
    }
  }
  if (quote != 0) Fail("the worker command '{}' has an unclosed {} quote", command, quote);
  if (in_word) argv.push_back(word);
  if (argv.empty()) Fail("the worker command is empty");
  return argv;
}

ChildProcess::ChildProcess(const ProcessOptions& options) : command_(JoinCommand(options.argv)) {
  if (options.argv.empty() || options.argv[0].empty()) Fail("cannot start a worker: the command is empty");
  int to_child[2], from_child[2];
  if (::pipe2(to_child, O_CLOEXEC) != 0)
    Fail("cannot start worker '{}': pipe: {}", command_, std::strerror(errno));
  if (::pipe2(from_child, O_CLOEXEC) != 0) {
    const int err = errno;
    ::close(to_child[0]);
    ::close(to_child[1]);
    Fail("cannot start worker '{}': pipe: {}", command_, std::strerror(err));
  }
  int child_in = AboveStandardFds(to_child[0]), child_out = AboveStandardFds(from_child[1]);
  stdin_fd_ = to_child[1];
  stdout_fd_ = from_child[0];

  int rc = 0;
  {
    SpawnSetup setup;
    // dup2 clears close-on-exec on the target; every other descriptor of ours is closed in the child.
    posix_spawn_file_actions_adddup2(&setup.actions, child_in, STDIN_FILENO);
    posix_spawn_file_actions_adddup2(&setup.actions, child_out, STDOUT_FILENO);
    if (!options.stderr_path.empty()) {
      posix_spawn_file_actions_addopen(&setup.actions, STDERR_FILENO, options.stderr_path.c_str(),
                                       O_WRONLY | O_CREAT | O_APPEND, 0644);
    }
#if defined(__GLIBC__) && (__GLIBC__ > 2 || (__GLIBC__ == 2 && __GLIBC_MINOR__ >= 34))
    posix_spawn_file_actions_addclosefrom_np(&setup.actions, 3);
#endif
    sigset_t mask;
    sigemptyset(&mask);
    posix_spawnattr_setsigmask(&setup.attr, &mask);
    sigset_t defaults;
    sigemptyset(&defaults);
    for (int s : kSignalsToDefault) sigaddset(&defaults, s);
    posix_spawnattr_setsigdefault(&setup.attr, &defaults);
    posix_spawnattr_setflags(&setup.attr, POSIX_SPAWN_SETSIGMASK | POSIX_SPAWN_SETSIGDEF);

    std::vector<std::string> argv = options.argv;
    std::vector<std::string> env = ChildEnvironment(options.environment);
    std::vector<char*> argv_c = CStrings(argv), env_c = CStrings(env);
    const bool has_slash = options.argv[0].find('/') != std::string::npos;
    rc = has_slash ? ::posix_spawn(&pid_, argv_c[0], &setup.actions, &setup.attr, argv_c.data(), env_c.data())
                   : ::posix_spawnp(&pid_, argv_c[0], &setup.actions, &setup.attr, argv_c.data(), env_c.data());
  }
  ::close(child_in);
  ::close(child_out);
  if (rc != 0) {
    CloseFd(stdin_fd_);
    CloseFd(stdout_fd_);
    pid_ = -1;
    Fail("cannot start worker '{}': {}", command_, std::strerror(rc));
  }
}

ChildProcess::~ChildProcess() {
  if (pid_ > 0 && !exit_) Kill(kDefaultTermGraceSeconds);
  CloseFd(stdin_fd_);
  CloseFd(stdout_fd_);
}

bool ChildProcess::WriteLine(const std::string& line) {
  if (stdin_fd_ < 0) return false;
  const std::string data = line + "\n";
  // A write to a pipe whose reader is gone raises SIGPIPE, which would end us: block it in this thread for the
  // write and take a SIGPIPE that the write raised, so that the write reports EPIPE instead.
  sigset_t pipe_set, old_mask, pending;
  sigemptyset(&pipe_set);
  sigaddset(&pipe_set, SIGPIPE);
  pthread_sigmask(SIG_BLOCK, &pipe_set, &old_mask);
  sigpending(&pending);
  const bool was_pending = sigismember(&pending, SIGPIPE) == 1;
  bool ok = true;
  std::size_t done = 0;
  while (done < data.size()) {
    const ssize_t n = ::write(stdin_fd_, data.data() + done, data.size() - done);
    if (n < 0) {
      if (errno == EINTR) continue;
      ok = false;
      break;
    }
    done += static_cast<std::size_t>(n);
  }
  if (!ok && !was_pending) {
    const timespec no_wait{0, 0};
    while (::sigtimedwait(&pipe_set, nullptr, &no_wait) < 0 && errno == EINTR) {
    }
  }
  pthread_sigmask(SIG_SETMASK, &old_mask, nullptr);
  if (!ok) CloseFd(stdin_fd_);
  return ok;
}

void ChildProcess::CloseStdin() { CloseFd(stdin_fd_); }

ReadResult ChildProcess::ReadLine(std::string* line, double timeout_s) {
  const auto deadline =
      Clock::now() + std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(timeout_s));
  char chunk[kReadChunkBytes];
  for (;;) {
    const std::size_t newline = buffer_.find('\n');
    if (newline != std::string::npos) {
      line->assign(buffer_, 0, newline);
      buffer_.erase(0, newline + 1);
      return ReadResult::kLine;
    }
    if (buffer_.size() > kMaxLineBytes)
      Fail("worker '{}' printed a line longer than {} bytes", command_, kMaxLineBytes);
    // A partial line at the end of the output is dropped: the worker ended in the middle of a reply.
    if (stdout_fd_ < 0) return ReadResult::kEndOfFile;
    const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(deadline - Clock::now()).count();
    if (left <= 0) return ReadResult::kTimeout;
    pollfd pfd{stdout_fd_, POLLIN, 0};
    const int ready = ::poll(&pfd, 1, static_cast<int>(std::min<long long>(left, 1 << 30)));
    if (ready < 0) {
      if (errno == EINTR) continue;
      Fail("worker '{}': poll failed: {}", command_, std::strerror(errno));
    }
    if (ready == 0) continue;  // the deadline check above ends the loop
    const ssize_t n = ::read(stdout_fd_, chunk, sizeof chunk);
    if (n < 0) {
      if (errno == EINTR || errno == EAGAIN) continue;
      Fail("worker '{}': read failed: {}", command_, std::strerror(errno));
    }
    if (n == 0) {
      CloseFd(stdout_fd_);
      continue;
    }
    buffer_.append(chunk, static_cast<std::size_t>(n));
  }
}

std::optional<ExitStatus> ChildProcess::Poll() {
  if (exit_ || pid_ <= 0) return exit_;
  int status = 0;
  pid_t r;
  do {
    r = ::waitpid(pid_, &status, WNOHANG);
  } while (r < 0 && errno == EINTR);
  if (r == pid_) exit_ = FromWaitStatus(status);
  if (r < 0) exit_ = ExitStatus{-1, 0};  // reaped by someone else: it is gone
  return exit_;
}

std::optional<ExitStatus> ChildProcess::WaitFor(double timeout_s) {
  const auto deadline =
      Clock::now() + std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(timeout_s));
  for (;;) {
    if (Poll()) return exit_;
    if (Clock::now() >= deadline) return std::nullopt;
    std::this_thread::sleep_for(kReapPollInterval);
  }
}

ExitStatus ChildProcess::Kill(double grace_s) {
  if (pid_ <= 0) return ExitStatus{};
  if (!Poll()) {
    ::kill(pid_, SIGTERM);
    if (!WaitFor(grace_s)) {
      ::kill(pid_, SIGKILL);
      int status = 0;
      pid_t r;
      do {
        r = ::waitpid(pid_, &status, 0);
      } while (r < 0 && errno == EINTR);
      exit_ = r == pid_ ? FromWaitStatus(status) : ExitStatus{-1, SIGKILL};
    }
  }
  CloseFd(stdin_fd_);
  CloseFd(stdout_fd_);
  return *exit_;
}

}  // namespace satsplat::worker
