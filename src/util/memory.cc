#include "util/memory.h"

#if defined(__GLIBC__)
#include <malloc.h>
#endif

#include <atomic>

#include "util/error.h"

namespace satsplat {
namespace {
std::atomic<std::size_t> g_allocation_budget{kDefaultAllocationBudgetBytes};
}  // namespace

void SetAllocationBudgetBytes(std::size_t bytes) { g_allocation_budget = bytes; }

std::size_t AllocationBudgetBytes() { return g_allocation_budget; }

void CheckAllocation(const std::string& path, double bytes, const std::string& what) {
  const double budget = double(AllocationBudgetBytes());
  if (!(bytes <= budget)) {
    constexpr double kMiB = 1024.0 * 1024.0;
    FailFile(path, "{} needs {:.0f} MiB, more than the allocation budget of {:.0f} MiB (job.max_alloc_mib)", what,
             bytes / kMiB, budget / kMiB);
  }
}

bool KeepFreedMemoryForReuse() {
#if defined(__GLIBC__)
  // Setting the mmap threshold explicitly also turns off glibc's dynamic adjustment of it.
  const bool mmap_ok = mallopt(M_MMAP_THRESHOLD, int(kHeapBlockLimitBytes)) == 1;
  const bool trim_ok = mallopt(M_TRIM_THRESHOLD, int(kHeapTrimBytes)) == 1;
  return mmap_ok && trim_ok;
#else
  return true;
#endif
}

}  // namespace satsplat
