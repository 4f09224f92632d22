#include "core/common/allocator.h"

#include <cstdlib>  // defines __GLIBC__ (via <features.h>) before it is tested below

#if defined(__GLIBC__)
#include <malloc.h>
#endif

namespace reacq {

bool ConfigureAllocatorForFrames() {
#if defined(__GLIBC__)
  // One arena: a worker thread's own arena is made of 64 MB heaps that glibc unmaps when they
  // empty, whatever the thresholds, so a 200 MB pyramid allocated in a server or TBB worker was
  // faulted in again on every frame (tests/core/allocator_test.cc: ~100,000 faults per frame's
  // worth of buffers without this, 0 with it). Frames are few per second; the lock is not
  // contended.
  const bool arena_ok = mallopt(M_ARENA_MAX, 1) == 1;
  // Setting either threshold turns off glibc's dynamic adjustment, so both are set.
  const bool mmap_ok = mallopt(M_MMAP_THRESHOLD, 256 * 1024 * 1024) == 1;
  const bool trim_ok = mallopt(M_TRIM_THRESHOLD, 1024 * 1024 * 1024) == 1;
  return arena_ok && mmap_ok && trim_ok;
#else
  return true;
#endif
}

}  // namespace reacq
