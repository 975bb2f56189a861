#include "util/atomic_file.h"

#include <gtest/gtest.h>

#include <filesystem>

#include "util/error.h"

namespace satsplat {
namespace {
namespace fs = std::filesystem;

fs::path FreshDir(const std::string& name) {
  const fs::path d = fs::temp_directory_path() / ("satsplat_util_" + name);
  fs::remove_all(d);
  fs::create_directories(d);
  return d;
}

TEST(AtomicFile, WritesAndReadsBack) {
  const fs::path d = FreshDir("write");
  WriteTextAtomically(d / "a.txt", "hello\n");
  EXPECT_EQ(ReadTextFile(d / "a.txt"), "hello\n");
  WriteTextAtomically(d / "a.txt", "second");
  EXPECT_EQ(ReadTextFile(d / "a.txt"), "second");
  EXPECT_EQ(std::distance(fs::directory_iterator(d), fs::directory_iterator()), 1);
}

TEST(AtomicFile, FailedWriteLeavesTargetAndNoTemporary) {
  const fs::path d = FreshDir("fail");
  WriteTextAtomically(d / "a.txt", "old");
  EXPECT_THROW(WriteAtomically(d / "a.txt",
                               [](const fs::path& tmp) {
                                 WriteTextAtomically(tmp, "partial");
                                 throw Error("disk full");
                               }),
               Error);
  EXPECT_EQ(ReadTextFile(d / "a.txt"), "old");
  EXPECT_EQ(std::distance(fs::directory_iterator(d), fs::directory_iterator()), 1);
}

TEST(AtomicFile, ReadErrorsNameTheFile) {
  const fs::path d = FreshDir("read");
  try {
    ReadTextFile(d / "missing.txt");
    FAIL() << "no exception";
  } catch (const FileError& e) {
    EXPECT_EQ(e.path(), (d / "missing.txt").string());
    EXPECT_NE(std::string(e.what()).find("no such file"), std::string::npos);
  }
  EXPECT_THROW(ReadTextFile(d), FileError);
}

}  // namespace
}  // namespace satsplat
