#pragma once
#include <cstddef>

namespace pceslam::bench {

/// The machine's own timing noise: the same fixed computation (about `work_ms` on one core),
/// started every 100 ms like a sweep, `periods` times, on one thread and then split over
/// `threads` with TBB; prints the wall and CPU time percentiles as key=value lines. A p99 that
/// is a multiple of the median here is the machine's (a shared host), not the pipeline's.
int bench_jitter(double work_ms, std::size_t periods, std::size_t threads);

}  // namespace pceslam::bench
