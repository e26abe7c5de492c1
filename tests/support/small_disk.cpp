#include "support/small_disk.hpp"

#include <fcntl.h>
#include <sched.h>
#include <sys/mount.h>
#include <sys/statvfs.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <vector>

namespace pceslam::test {
namespace fs = std::filesystem;
namespace {

/// This thread in a mount namespace of its own whose mounts do not propagate to the host's;
/// once per thread. Empty, or why not.
std::string own_mount_namespace() {
  thread_local std::string result = [] {
    if (::unshare(CLONE_NEWNS) != 0) return "unshare(CLONE_NEWNS): " + std::string(std::strerror(errno));
    if (::mount(nullptr, "/", nullptr, MS_REC | MS_PRIVATE, nullptr) != 0) {
      return "making / private in the new mount namespace: " + std::string(std::strerror(errno));
    }
    return std::string();
  }();
  return result;
}

}  // namespace

SmallDisk::SmallDisk(fs::path dir, std::uint64_t bytes) : dir_(std::move(dir)) {
  fs::create_directories(dir_);
  why_not_ = own_mount_namespace();
  if (!why_not_.empty()) {
    why_not_ = "a tmpfs cannot be mounted here (" + why_not_ + "; needs CAP_SYS_ADMIN)";
    return;
  }
  const std::string options = "size=" + std::to_string(bytes) + ",mode=0755";
  if (::mount("pceslam-test", dir_.c_str(), "tmpfs", MS_NOSUID | MS_NODEV, options.c_str()) != 0) {
    why_not_ = "mounting a tmpfs on " + dir_.string() + " failed: " + std::strerror(errno);
    return;
  }
  mounted_ = true;
}

SmallDisk::~SmallDisk() {
  if (mounted_) ::umount2(dir_.c_str(), MNT_DETACH);
}

std::uint64_t SmallDisk::free_bytes() const {
  struct statvfs s {};
  if (::statvfs(dir_.c_str(), &s) != 0) return 0;
  return static_cast<std::uint64_t>(s.f_bavail) * s.f_frsize;
}

void SmallDisk::fill(std::uint64_t leave) {
  const fs::path filler = dir_ / "filler";
  const int fd = ::open(filler.c_str(), O_WRONLY | O_CREAT | O_APPEND | O_CLOEXEC, 0644);
  if (fd < 0) return;
  const std::vector<char> block(4096, 'x');
  while (free_bytes() > leave) {
    const std::uint64_t want = std::min<std::uint64_t>(block.size(), free_bytes() - leave);
    if (::write(fd, block.data(), want) <= 0) break;
  }
  ::close(fd);
}

void SmallDisk::unfill() { fs::remove(dir_ / "filler"); }

}  // namespace pceslam::test
