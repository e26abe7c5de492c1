#include "pceslam/drivers/files.hpp"

#include <fcntl.h>
#include <sys/file.h>
#include <unistd.h>

#include <cerrno>
#include <stdexcept>
#include <string>
#include <utility>

namespace pceslam::drivers {
namespace fs = std::filesystem;
namespace {

[[noreturn]] void fail(int err, const std::string& what) { throw std::system_error(err, std::generic_category(), what); }

}  // namespace

void write_file_atomic(const fs::path& path, std::string_view bytes, bool sync_dir) {
  const fs::path tmp = path.string() + ".tmp";
  const int fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd < 0) fail(errno, "cannot create " + tmp.string());
  std::size_t done = 0;
  int err = 0;
  std::string step;
  while (done < bytes.size()) {
    const ssize_t n = ::write(fd, bytes.data() + done, bytes.size() - done);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) {
      err = n < 0 ? errno : EIO;
      step = "writing " + tmp.string() + " (" + std::to_string(done) + " of " + std::to_string(bytes.size()) + " bytes written)";
      break;
    }
    done += static_cast<std::size_t>(n);
  }
  // fsync and close report what delayed allocation found only then (a full disk on NFS or ext4).
  if (err == 0 && ::fsync(fd) != 0) {
    err = errno;
    step = "fsync of " + tmp.string();
  }
  if (::close(fd) != 0 && err == 0) {
    err = errno;
    step = "closing " + tmp.string();
  }
  if (err == 0 && ::rename(tmp.c_str(), path.c_str()) != 0) {
    err = errno;
    step = "renaming " + tmp.string() + " to " + path.filename().string();
  }
  if (err != 0) {
    ::unlink(tmp.c_str());
    fail(err, step);
  }
  if (sync_dir) sync_directory(path.parent_path().empty() ? fs::path(".") : path.parent_path());
}

void sync_directory(const fs::path& dir) {
  const int fd = ::open(dir.c_str(), O_DIRECTORY | O_RDONLY | O_CLOEXEC);
  if (fd < 0) fail(errno, "cannot open the directory " + dir.string() + " to sync it");
  const int rc = ::fsync(fd);
  const int err = errno;
  ::close(fd);
  if (rc != 0) fail(err, "fsync of the directory " + dir.string());
}

bool is_disk_full(const std::error_code& ec) noexcept {
  return ec.category() == std::generic_category() && (ec.value() == ENOSPC || ec.value() == EDQUOT);
}

FileLock::FileLock(const fs::path& path) {
  fd_ = ::open(path.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0644);
  if (fd_ < 0) fail(errno, "cannot open " + path.string());
  if (::flock(fd_, LOCK_EX | LOCK_NB) != 0) {
    const int err = errno;
    char buf[32] = {};
    const ssize_t n = ::pread(fd_, buf, sizeof buf - 1, 0);
    ::close(fd_);
    fd_ = -1;
    if (err != EWOULDBLOCK) fail(err, "cannot lock " + path.string());
    std::string holder(buf, n > 0 ? static_cast<std::size_t>(n) : 0);
    while (!holder.empty() && (holder.back() == '\n' || holder.back() == ' ')) holder.pop_back();
    throw std::runtime_error(path.string() + " is locked by another writer" + (holder.empty() ? std::string() : " (pid " + holder + ")"));
  }
  const std::string pid = std::to_string(::getpid()) + "\n";
  if (::ftruncate(fd_, 0) != 0 || ::pwrite(fd_, pid.data(), pid.size(), 0) != static_cast<ssize_t>(pid.size())) {
    // The pid is for the message of whoever finds it locked; the lock holds without it.
  }
}

FileLock::FileLock(FileLock&& other) noexcept : fd_(std::exchange(other.fd_, -1)) {}

FileLock& FileLock::operator=(FileLock&& other) noexcept {
  if (this != &other) {
    if (fd_ >= 0) ::close(fd_);
    fd_ = std::exchange(other.fd_, -1);
  }
  return *this;
}

FileLock::~FileLock() {
  if (fd_ >= 0) ::close(fd_);
}

}  // namespace pceslam::drivers
