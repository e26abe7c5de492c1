#include "pceslam/drivers/process.hpp"

#include <malloc.h>

namespace pceslam::drivers {

bool retain_freed_memory() noexcept {
  constexpr int mmap_threshold = 32 * 1024 * 1024;  // DEFAULT_MMAP_THRESHOLD_MAX on 64-bit glibc
  constexpr int trim_threshold = 1024 * 1024 * 1024;
  const bool mmap_ok = mallopt(M_MMAP_THRESHOLD, mmap_threshold) == 1;
  const bool trim_ok = mallopt(M_TRIM_THRESHOLD, trim_threshold) == 1;
  return mmap_ok && trim_ok;
}

}  // namespace pceslam::drivers
