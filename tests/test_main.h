#pragma once

#include <cstdint>
#include <filesystem>

namespace satsplat::testing {
// Seed for the running test, derived from its name (see test_main.cc).
std::uint64_t TestSeed();
// The system's temporary folder as it was when the test process started. Each test process runs with TMPDIR set to
// a folder of its own under it (std::filesystem::temp_directory_path() and the commands it starts write there),
// removed with its contents when the process ends; this one is for caches that outlive a process on purpose.
std::filesystem::path SharedTempDir();
}  // namespace satsplat::testing
