#include "worker/process.h"

#include <fcntl.h>
#include <gtest/gtest.h>
#include <signal.h>
#include <unistd.h>

#include "test_util.h"
#include "util/atomic_file.h"

namespace satsplat::worker {
namespace {

namespace fs = std::filesystem;

ProcessOptions Shell(const std::string& script) {
  ProcessOptions p;
  p.argv = {"/bin/sh", "-c", script};
  return p;
}

TEST(ChildProcess, TalksLinesOverItsStdinAndStdout) {
  ChildProcess child(Shell("echo ready; read x; echo \"got $x\"; read y; echo \"and $y\""));
  std::string line;
  ASSERT_EQ(child.ReadLine(&line, 10), ReadResult::kLine);
  EXPECT_EQ(line, "ready");
  ASSERT_TRUE(child.WriteLine("one"));
  ASSERT_TRUE(child.WriteLine("two"));
  ASSERT_EQ(child.ReadLine(&line, 10), ReadResult::kLine);
  EXPECT_EQ(line, "got one");
  ASSERT_EQ(child.ReadLine(&line, 10), ReadResult::kLine);
  EXPECT_EQ(line, "and two");
  EXPECT_EQ(child.ReadLine(&line, 10), ReadResult::kEndOfFile);
  const std::optional<ExitStatus> status = child.WaitFor(10);
  ASSERT_TRUE(status.has_value());
  EXPECT_EQ(status->code, 0);
  EXPECT_EQ(status->Describe(), "exited with status 0");
}

TEST(ChildProcess, ReadTimesOutAndKillEndsTheChild) {
  ChildProcess child(Shell("exec sleep 30"));
  std::string line;
  EXPECT_EQ(child.ReadLine(&line, 0.2), ReadResult::kTimeout);
  const ExitStatus status = child.Kill();
  EXPECT_EQ(status.signal, SIGTERM);
  EXPECT_EQ(status.Describe().rfind("was killed by signal 15", 0), 0u) << status.Describe();
}

TEST(ChildProcess, KillFallsBackToSigkill) {
  ChildProcess child(Shell("trap '' TERM; echo ready; while true; do sleep 1; done"));
  std::string line;
  ASSERT_EQ(child.ReadLine(&line, 10), ReadResult::kLine);  // the trap is set
  EXPECT_EQ(child.Kill(0.2).signal, SIGKILL);
}

TEST(ChildProcess, GetsTheEnvironmentAdditionsAndNoOtherDescriptors) {
  const fs::path dir = testing::FreshDir("worker", "process_fds");
  const int leaky = ::open((dir / "f").c_str(), O_WRONLY | O_CREAT, 0644);  // no O_CLOEXEC
  ASSERT_GT(leaky, 2);
  ProcessOptions p = Shell(fmt::format(
      "echo \"$SATSPLAT_TEST_VAR\"; if [ -e /proc/$$/fd/{} ]; then echo leaked; else echo closed; fi", leaky));
  p.environment = {{"SATSPLAT_TEST_VAR", "gpu 3"}, {"PATH", "/usr/bin:/bin"}};
  ChildProcess child(p);
  std::string line;
  ASSERT_EQ(child.ReadLine(&line, 10), ReadResult::kLine);
  EXPECT_EQ(line, "gpu 3");
  ASSERT_EQ(child.ReadLine(&line, 10), ReadResult::kLine);
  EXPECT_EQ(line, "closed");
  ::close(leaky);
}

TEST(ChildProcess, StderrGoesToTheLogFile) {
  const fs::path dir = testing::FreshDir("worker", "process_log");
  ProcessOptions p = Shell("echo 'to the log' >&2; echo done");
  p.stderr_path = dir / "worker.log";
  ChildProcess child(p);
  std::string line;
  ASSERT_EQ(child.ReadLine(&line, 10), ReadResult::kLine);
  ASSERT_TRUE(child.WaitFor(10).has_value());
  EXPECT_EQ(ReadTextFile(dir / "worker.log"), "to the log\n");
}

TEST(ChildProcess, WritingToAChildThatExitedReturnsFalse) {
  ChildProcess child(Shell("exit 4"));
  const std::optional<ExitStatus> status = child.WaitFor(10);
  ASSERT_TRUE(status.has_value());
  EXPECT_EQ(status->code, 4);
  EXPECT_FALSE(child.WriteLine("anyone there?"));  // EPIPE, and no SIGPIPE ends the test
}

TEST(ChildProcess, AnExecutableThatDoesNotExistIsAnErrorAtOnce) {
  ProcessOptions p;
  p.argv = {"/nonexistent/satsplat-worker", "--backend", "x"};
  try {
    ChildProcess child(p);
    FAIL() << "no error";
  } catch (const Error& e) {
    EXPECT_STREQ(e.what(),
                 "cannot start worker '/nonexistent/satsplat-worker --backend x': No such file or directory");
  }
}

TEST(ChildProcess, ALongLineIsAnError) {
  ChildProcess child(Shell("head -c 2000000 /dev/zero | tr '\\0' x"));
  std::string line;
  EXPECT_THROW(child.ReadLine(&line, 10), Error);
}

TEST(SplitCommand, SplitsLikeTheShellWithoutExpansion) {
  using Argv = std::vector<std::string>;
  EXPECT_EQ(SplitCommand("satsplat worker  --backend classical"),
            (Argv{"satsplat", "worker", "--backend", "classical"}));
  EXPECT_EQ(SplitCommand(R"(python3 -m w --prompt 'a "sharp" $image' --dir "my models/flux" a\ b "")"),
            (Argv{"python3", "-m", "w", "--prompt", "a \"sharp\" $image", "--dir", "my models/flux", "a b", ""}));
  const Argv odd{"a b", "c'd", "", "$x"};
  EXPECT_EQ(SplitCommand(JoinCommand(odd)), odd);
  EXPECT_THROW(SplitCommand("python3 'unclosed"), Error);
  EXPECT_THROW(SplitCommand("   "), Error);
}

}  // namespace
}  // namespace satsplat::worker
