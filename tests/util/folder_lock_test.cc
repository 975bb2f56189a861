#include "util/folder_lock.h"

#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <climits>
#include <filesystem>
#include <optional>

#include "util/error.h"

namespace satsplat {
namespace {
namespace fs = std::filesystem;

TEST(FolderLock, ASecondHolderIsRefusedWithTheFirstOnesName) {
  const fs::path d = fs::temp_directory_path() / ("satsplat_lock_" + std::to_string(::getpid()));
  fs::remove_all(d);
  std::optional<FolderLock> first(std::in_place, d);
  try {
    FolderLock second(d);
    ADD_FAILURE() << "no error";
  } catch (const FileError& e) {
    EXPECT_EQ(e.path(), d.string());
    EXPECT_NE(std::string(e.what()).find("another satsplat process is writing here"), std::string::npos)
        << e.what();
    EXPECT_NE(std::string(e.what()).find("pid " + std::to_string(::getpid())), std::string::npos) << e.what();
  }
  first.reset();  // released with the descriptor, as at the holder's exit or death
  EXPECT_NO_THROW(FolderLock again(d));
}

TEST(FolderLock, AChildProcessSeesTheLock) {
  const fs::path d = fs::temp_directory_path() / ("satsplat_lock_child_" + std::to_string(::getpid()));
  fs::remove_all(d);
  FolderLock held(d);
  const pid_t child = ::fork();
  if (child == 0) {
    int code = 0;
    try {
      FolderLock other(d);
      code = 1;  // should not get it
    } catch (const FileError&) {
      code = 0;
    }
    ::_exit(code);
  }
  int status = 0;
  ASSERT_EQ(::waitpid(child, &status, 0), child);
  EXPECT_TRUE(WIFEXITED(status));
  EXPECT_EQ(WEXITSTATUS(status), 0);
}

// A forked child holds the lock: the parent is refused with the child's host and pid named; once the child has
// died (SIGKILL: no destructor runs), the kernel has released the lock and the parent takes it.
TEST(FolderLock, HeldByAChildUntilItDies) {
  const fs::path d = fs::temp_directory_path() / ("satsplat_lock_holder_" + std::to_string(::getpid()));
  fs::remove_all(d);
  int ready[2];
  ASSERT_EQ(::pipe(ready), 0);
  const pid_t child = ::fork();
  ASSERT_GE(child, 0);
  if (child == 0) {
    ::close(ready[0]);
    try {
      FolderLock held(d);
      const char ok = 'k';
      if (::write(ready[1], &ok, 1) != 1) ::_exit(2);
      for (;;) ::pause();  // until killed
    } catch (...) {
      ::_exit(1);
    }
  }
  ::close(ready[1]);
  char got = 0;
  ASSERT_EQ(::read(ready[0], &got, 1), 1);
  ::close(ready[0]);
  char host[HOST_NAME_MAX + 1] = {};
  ::gethostname(host, sizeof(host) - 1);
  try {
    FolderLock refused(d);
    ADD_FAILURE() << "the parent took a lock its child holds";
  } catch (const FileError& e) {
    const std::string m = e.what();
    EXPECT_NE(m.find("pid " + std::to_string(child)), std::string::npos) << m;
    EXPECT_NE(m.find(std::string("host ") + host), std::string::npos) << m;
    EXPECT_NE(m.find(d.string()), std::string::npos) << m;
  }
  ::kill(child, SIGKILL);
  int status = 0;
  ASSERT_EQ(::waitpid(child, &status, 0), child);
  EXPECT_TRUE(WIFSIGNALED(status));
  EXPECT_NO_THROW(FolderLock after(d));
}

}  // namespace
}  // namespace satsplat
