// The test processes' temporary folders (tests/process_temp_dir.h): each test process writes to a folder of its
// own, and the folders of test processes that are gone are removed by the next one.
#include "process_temp_dir.h"

#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <string>

#include "test_main.h"

namespace satsplat::testing {
namespace {

namespace fs = std::filesystem;

TEST(ProcessTempDir, EachTestProcessWritesToAFolderOfItsOwn) {
  const fs::path own = SharedTempDir() / ("satsplat-test-" + std::to_string(::getpid()));
  EXPECT_EQ(fs::temp_directory_path(), own);
  EXPECT_TRUE(fs::is_directory(own));
  EXPECT_EQ(std::string(std::getenv("TMPDIR")), own.string());  // the commands a test starts inherit it
}

TEST(ProcessTempDir, RemovesTheFoldersOfGoneProcessesAndItsOwnAtTheEnd) {
  // Inside this process's folder as the "system" one: a gone process's folder, a live one's and another file.
  const fs::path base = fs::temp_directory_path();
  const pid_t gone = ::fork();
  ASSERT_GE(gone, 0);
  if (gone == 0) ::_exit(0);
  int status = 0;
  ASSERT_EQ(::waitpid(gone, &status, 0), gone);
  const fs::path stale = base / ("satsplat-test-" + std::to_string(gone));
  const fs::path alive = base / ("satsplat-test-" + std::to_string(::getppid()));
  const fs::path other = base / "satsplat-test-notapid";
  for (const fs::path& d : {stale, alive, other}) {
    fs::create_directories(d);
    std::ofstream(d / "x.txt") << "x";
  }
  fs::path inner;
  {
    const ProcessTempDir nested;
    inner = fs::temp_directory_path();
    EXPECT_EQ(nested.shared(), base);
    EXPECT_EQ(inner, base / ("satsplat-test-" + std::to_string(::getpid())));
    std::ofstream(inner / "made.txt") << "y";
    EXPECT_FALSE(fs::exists(stale));
    EXPECT_TRUE(fs::exists(alive / "x.txt"));
    EXPECT_TRUE(fs::exists(other / "x.txt"));
  }
  EXPECT_FALSE(fs::exists(inner));
  EXPECT_EQ(fs::temp_directory_path(), base);  // TMPDIR is back
}

}  // namespace
}  // namespace satsplat::testing
