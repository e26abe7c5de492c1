#pragma once
// A small file system for the tests of a full disk: a tmpfs mounted in a mount namespace of the
// test's own thread, so that nothing outside the test process sees it and it is gone when the
// process ends, even if the test crashes. Processes the thread starts (Child) see it too.
#include <cstdint>
#include <filesystem>
#include <string>

namespace pceslam::test {

class SmallDisk {
 public:
  /// Mounts a tmpfs of `bytes` on `dir` (created). Needs CAP_SYS_ADMIN (root, or a container
  /// that grants it); else mounted() is false and why_not() says why, for the test to report.
  SmallDisk(std::filesystem::path dir, std::uint64_t bytes);
  ~SmallDisk();
  SmallDisk(const SmallDisk&) = delete;
  SmallDisk& operator=(const SmallDisk&) = delete;

  [[nodiscard]] bool mounted() const noexcept { return mounted_; }
  [[nodiscard]] const std::string& why_not() const noexcept { return why_not_; }
  [[nodiscard]] const std::filesystem::path& dir() const noexcept { return dir_; }
  /// Bytes a new file can still take.
  [[nodiscard]] std::uint64_t free_bytes() const;
  /// Fills the disk with the file `filler` until at most `leave` bytes are free.
  void fill(std::uint64_t leave = 0);
  /// Removes the filler: the space comes back.
  void unfill();

 private:
  std::filesystem::path dir_;
  bool mounted_ = false;
  std::string why_not_;
};

}  // namespace pceslam::test
