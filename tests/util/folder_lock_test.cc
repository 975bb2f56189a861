#include "util/folder_lock.h"

#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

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

}  // namespace
}  // namespace satsplat
