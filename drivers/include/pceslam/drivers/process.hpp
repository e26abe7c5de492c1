#pragma once
/// Process-wide policy of a program that runs the pipeline (pceslamd, pceslam-run, pceslam-bench):
/// the program's choice, made once at its start, not the algorithm's.

namespace pceslam::drivers {

/// Keep the memory a sweep frees for the next sweep instead of returning it to the kernel.
///
/// Each sweep allocates and frees a few megabytes (points, features, search results) on several
/// threads. glibc hands blocks above its mmap threshold, and the free top of each heap above its
/// trim threshold, back to the kernel, so the next sweep faults the same pages in again: on the
/// KITTI scans that was 14,000-16,000 page faults a run instead of 7,000, and feature extraction
/// took 18-20 ms instead of 8-9 ms in the runs where it happened (BENCHMARK.md). This raises both
/// thresholds (32 MiB, glibc's largest mmap threshold, and 1 GiB), the usual set-up of a real-time
/// process; resident memory then stays at its high-water mark. Call it once, before any thread
/// starts. False if the C library refused (then nothing changed and the program still works).
bool retain_freed_memory() noexcept;

}  // namespace pceslam::drivers
