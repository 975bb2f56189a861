#include "util/memory.h"

#include <gtest/gtest.h>

#include <cstdlib>
#include <cstring>

#if defined(__GLIBC__)
#include <malloc.h>
#endif

namespace satsplat {
namespace {

#if defined(__GLIBC__)
// Blocks below the limit come from the heap after the policy is set: glibc counts mmap'd blocks in hblks.
TEST(Memory, BlocksBelowTheLimitComeFromTheHeap) {
  ASSERT_TRUE(KeepFreedMemoryForReuse());
  const std::size_t size = kHeapBlockLimitBytes / 2;
  const auto before = mallinfo2().hblks;
  void* p = std::malloc(size);
  ASSERT_NE(p, nullptr);
  std::memset(p, 1, size);
  EXPECT_EQ(mallinfo2().hblks, before) << "a block of " << size << " bytes was mmap'd";
  std::free(p);
  // A block above the limit is still mmap'd (the limit is a limit, not a switch).
  void* q = std::malloc(2 * kHeapBlockLimitBytes);
  ASSERT_NE(q, nullptr);
  EXPECT_EQ(mallinfo2().hblks, before + 1);
  std::free(q);
}
#endif

TEST(Memory, SettingsAreWithinGlibcsRange) {
  EXPECT_LE(kHeapBlockLimitBytes, std::size_t(32) << 20);  // glibc's HEAP_MAX / 2 on 64-bit
  EXPECT_GT(kHeapTrimBytes, kHeapBlockLimitBytes);
}

}  // namespace
}  // namespace satsplat
