#include "util/memory.h"

#if defined(__GLIBC__)
#include <malloc.h>
#endif

namespace satsplat {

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
