// Process-wide allocator settings for programs that extract features from large frames.
#pragma once

namespace reacq {

// SIFT on a 1296x964 frame allocates its image pyramid (about 200 MB of float images, the
// largest 20 MB each) and frees it again, every frame. glibc's defaults hand blocks above its
// (dynamic, at most 32 MB) mmap threshold back to the kernel and trim the heap top beyond twice
// that, and a worker thread's arena unmaps its 64 MB heaps as they empty, so each frame faults
// the same pages in again. This keeps those blocks in the heap (one arena, mmap threshold 256 MB,
// trim threshold 1 GB): the process holds on to one frame's worth of buffers,
// in the main thread and in worker threads, instead of faulting them in per frame. Call once at
// the start of main; false if the allocator refused a setting; no-op outside glibc.
bool ConfigureAllocatorForFrames();

}  // namespace reacq
