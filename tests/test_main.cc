// Test main for every satsplat suite: a per-test seed derived from the test's full name, so a test sees the
// same random numbers whether it runs alone, filtered or in the whole suite.
#include "test_main.h"

#include <gtest/gtest.h>

#include <functional>
#include <string>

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
}  // namespace satsplat::testing

int main(int argc, char** argv) {
  ::testing::InitGoogleTest(&argc, argv);
  ::testing::UnitTest::GetInstance()->listeners().Append(new satsplat::testing::SeedListener);
  return RUN_ALL_TESTS();
}
