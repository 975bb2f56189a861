#pragma once
// A child process with pipes on its stdin and stdout (docs/formats.md, "The worker protocol"). Started with
// posix_spawn, not fork: a rank of an MPI job holds pinned memory, GPU contexts and network handles that a fork
// would duplicate (or break); posix_spawn execs at once. The child gets only fds 0, 1 and 2 (all others are
// closed), the default signal dispositions and an empty signal mask. Its stderr goes to a log file (appended) or
// to ours. Reads are poll-based with a deadline; the destructor kills (SIGTERM, then SIGKILL) and reaps.

#include <sys/types.h>

#include <filesystem>
#include <optional>
#include <string>
#include <utility>
#include <vector>

namespace satsplat::worker {

// How long a child has to exit after SIGTERM before it gets SIGKILL.
inline constexpr double kDefaultTermGraceSeconds = 5.0;
// The longest line read from a child; a longer one is an error (a worker printing a dump, not a reply).
inline constexpr std::size_t kMaxLineBytes = 1 << 20;

struct ProcessOptions {
  // argv[0] is a path (with a '/') or a name looked up in PATH.
  std::vector<std::string> argv;
  // Added to (or replacing in) our environment, e.g. {"CUDA_VISIBLE_DEVICES", "1"}.
  std::vector<std::pair<std::string, std::string>> environment;
  // The child's stderr is appended to this file; empty: the child writes to our stderr.
  std::filesystem::path stderr_path;
};

// How a child ended: exited with `code`, or was killed by `signal`.
struct ExitStatus {
  int code = 0;
  int signal = 0;
  std::string Describe() const;  // "exited with status 1", "was killed by signal 9 (Killed)"
};

enum class ReadResult { kLine, kEndOfFile, kTimeout };

class ChildProcess {
 public:
  // Throws satsplat::Error naming the command when it cannot be started (no such file, not executable).
  explicit ChildProcess(const ProcessOptions& options);
  ~ChildProcess();  // Kill(kDefaultTermGraceSeconds) when still running
  ChildProcess(const ChildProcess&) = delete;
  ChildProcess& operator=(const ChildProcess&) = delete;

  pid_t pid() const { return pid_; }
  // The command line as one string, for messages.
  const std::string& command() const { return command_; }

  // Writes `line` and a newline to the child's stdin; false when the child closed it (it exited).
  bool WriteLine(const std::string& line);
  // Closes the child's stdin (a well-behaved worker exits on end of file).
  void CloseStdin();
  // Reads one line (without its newline) from the child's stdout, waiting at most timeout_s seconds.
  // Throws satsplat::Error when the line is longer than kMaxLineBytes.
  ReadResult ReadLine(std::string* line, double timeout_s);

  // The exit status once the child has ended (reaps it), or nullopt while it runs.
  std::optional<ExitStatus> Poll();
  // Waits up to timeout_s seconds for the child to end.
  std::optional<ExitStatus> WaitFor(double timeout_s);
  // SIGTERM, up to grace_s seconds, then SIGKILL; reaps. Returns how it ended.
  ExitStatus Kill(double grace_s = kDefaultTermGraceSeconds);

 private:
  pid_t pid_ = -1;
  int stdin_fd_ = -1, stdout_fd_ = -1;
  std::string command_;
  std::string buffer_;  // bytes read past the last returned line
  std::optional<ExitStatus> exit_;
};

// The command line as the shell would show it, for messages ("python3 worker.py --backend x").
std::string JoinCommand(const std::vector<std::string>& argv);
// Splits a command line written as one string (a configuration value such as
// "python3 -m satsplat_worker --backend 'flux2-klein'") into argv: words separated by blanks, single quotes
// taken literally, double quotes and backslashes as in the shell; no expansion. Throws Error on an unclosed
// quote or an empty command.
std::vector<std::string> SplitCommand(const std::string& command);

}  // namespace satsplat::worker
