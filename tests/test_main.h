#pragma once

#include <cstdint>

namespace satsplat::testing {
// Seed for the running test, derived from its name (see test_main.cc).
std::uint64_t TestSeed();
}  // namespace satsplat::testing
