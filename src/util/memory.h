#pragma once
// Process-wide allocator policy for the optimisation's per-step buffers, and the budget of allocations whose size
// an input decides.

#include <cstddef>
#include <string>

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

// The most one allocation whose size comes from an input may take (a raster read or window, a DSM grid): a header
// claiming 60,000 x 60,000 pixels, or an area far larger than meant, is refused naming the file and the size
// instead of ending in std::bad_alloc. 16 GiB by default; the tile job sets it from job.max_alloc_mib.
inline constexpr std::size_t kDefaultAllocationBudgetBytes = std::size_t(16) << 30;
void SetAllocationBudgetBytes(std::size_t bytes);
std::size_t AllocationBudgetBytes();
// FileError naming `path`: "<what> needs N MiB, more than the allocation budget of M MiB (job.max_alloc_mib)"
// when `bytes` (a double: sizes multiplied from a header cannot overflow) exceeds the budget.
void CheckAllocation(const std::string& path, double bytes, const std::string& what);

}  // namespace satsplat
