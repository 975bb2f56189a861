// Test main for every satsplat suite: a per-test seed derived from the test's full name, so a test sees the
// same random numbers whether it runs alone, filtered or in the whole suite; and a temporary folder per test
// process (TMPDIR), removed when the process ends, so that the suites leave nothing behind in the system's
// (SATSPLAT_KEEP_TEST_DIRS=1 keeps it for a look).
#include "test_main.h"

#include <gtest/gtest.h>

#include <functional>
#include <string>

#include "process_temp_dir.h"

namespace satsplat::testing {
namespace {
std::uint64_t g_seed = 0;

class SeedListener : public ::testing::EmptyTestEventListener {
  void OnTestStart(const ::testing::TestInfo& info) override {
    const std::string name = std::string(info.test_suite_name()) + "." + info.name();
    g_seed = std::hash<std::string>{}(name);
  }
};
}  // namespace

std::uint64_t TestSeed() { return g_seed; }

namespace {
std::filesystem::path g_shared_temp;  // set by main
}  // namespace

std::filesystem::path SharedTempDir() {
  return g_shared_temp.empty() ? std::filesystem::temp_directory_path() : g_shared_temp;
}
}  // namespace satsplat::testing

int main(int argc, char** argv) {
  ::testing::InitGoogleTest(&argc, argv);
  ::testing::UnitTest::GetInstance()->listeners().Append(new satsplat::testing::SeedListener);
  const satsplat::testing::ProcessTempDir temp;
  satsplat::testing::g_shared_temp = temp.shared();
  return RUN_ALL_TESTS();
}
