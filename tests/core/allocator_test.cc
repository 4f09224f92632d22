// core/common/allocator: the settings are accepted, and a frame's worth of buffers (SIFT's image
// pyramid) freed and allocated again in a worker thread is served from memory the process
// already holds, without page faults. With glibc's defaults each round faults every page in
// again (about 51,000 faults per round here), and so it does with only the thresholds raised.
#include "core/common/allocator.h"

#include <sys/resource.h>

#include <cstdlib>
#include <cstring>
#include <thread>

#include <gtest/gtest.h>

namespace reacq {
namespace {

long MinorFaults() {
  rusage usage{};
  getrusage(RUSAGE_SELF, &usage);
  return usage.ru_minflt;
}

TEST(AllocatorTest, AFramesBuffersAreNotFaultedInAgainInAWorkerThread) {
#if !defined(__GLIBC__)
  GTEST_SKIP() << "the settings are glibc's";
#endif
#if defined(__SANITIZE_ADDRESS__) || defined(__SANITIZE_THREAD__)
  GTEST_SKIP() << "a sanitizer's allocator stands in for glibc's: its settings do not apply";
#endif
  ASSERT_TRUE(ConfigureAllocatorForFrames());
  // Ten 20 MB buffers alive at once: the doubled 1296x964 float image and its pyramid levels.
  constexpr int kBuffers = 10;
  constexpr size_t kBytes = 20u << 20;
  long faults = -1;
  std::thread worker([&] {
    long after_warmup = 0;
    for (int round = 0; round < 4; ++round) {
      if (round == 2) after_warmup = MinorFaults();
      unsigned char* p[kBuffers];
      for (auto& b : p) {
        b = static_cast<unsigned char*>(std::malloc(kBytes));
        if (b == nullptr) return;
        std::memset(b, round + 1, kBytes);  // touch every page
      }
      for (auto* b : p) std::free(b);
    }
    faults = MinorFaults() - after_warmup;
  });
  worker.join();
  ASSERT_GE(faults, 0) << "allocation failed";
  // Two rounds of 51,200 pages each would fault ~100,000 times if the buffers went back to the
  // kernel on free.
  EXPECT_LT(faults, 2000) << faults << " page faults for two rounds of " << kBuffers << " x "
                          << kBytes << " bytes";
}

}  // namespace
}  // namespace reacq
