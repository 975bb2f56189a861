#pragma once
// Process-wide allocator policy for the optimisation's per-step buffers.

#include <cstddef>

namespace satsplat {

// Blocks up to this size come from the reusable heap instead of fresh mmap'd pages. glibc's default (a dynamic
// threshold starting at 128 KiB) hands each per-step image, gradient and render buffer of a tile (0.5-20 MB) back
// to the kernel when it is freed, so every iteration page-faults and zeroes them again, a large share of the run
// time (docs/benchmarks.md, "Allocator policy", measures it). 32 MiB is glibc's ceiling for this setting on
// 64-bit.
inline constexpr std::size_t kHeapBlockLimitBytes = std::size_t(32) << 20;
// Freed heap memory above this much is returned to the kernel; high so that a tile's working set is kept.
inline constexpr std::size_t kHeapTrimBytes = std::size_t(1) << 30;

// Applies the two settings above (glibc only; elsewhere nothing). Call once at start-up, before threads start.
// Returns false where the allocator refused a setting.
bool KeepFreedMemoryForReuse();

}  // namespace satsplat
