#pragma once
/// Files written so that neither a crash nor a full disk leaves a torn one: the bytes go to a
/// temporary file beside the target through write(2), which reports a full disk as ENOSPC. (A
/// writer that maps its output, as PCL's binary PCD writer does, gets SIGBUS instead when the
/// file system cannot back a page: on a full tmpfs that killed pceslamd.)
#include <filesystem>
#include <string>
#include <string_view>
#include <system_error>

namespace pceslam::drivers {

/// Writes `bytes` to `path` atomically: PATH.tmp written in full, fsync'd, renamed onto `path`,
/// then (when `sync_directory`) the directory fsync'd so that the new name is durable too. On any
/// failure the temporary file is removed and std::system_error is thrown with the errno and a
/// message naming the file and how far the write got; the previous `path`, if any, is untouched.
void write_file_atomic(const std::filesystem::path& path, std::string_view bytes, bool sync_directory = true);

/// fsync of a directory: what makes the renames into it durable. Throws std::system_error.
void sync_directory(const std::filesystem::path& dir);

/// True for the errors of a file system with no room left (ENOSPC, EDQUOT), which space freed
/// later cures; false for the others (permissions, I/O errors, a read-only file system).
[[nodiscard]] bool is_disk_full(const std::error_code& ec) noexcept;

/// An exclusive lock (flock(2), advisory) on the file `path` (created; it holds the locking
/// process's pid), held while the object lives and released by the kernel when the process dies,
/// however it dies. Throws std::runtime_error naming the path and the pid holding it when another
/// open holds it (another process, or another lock on it in this one), std::system_error when the
/// file cannot be opened.
class FileLock {
 public:
  explicit FileLock(const std::filesystem::path& path);
  FileLock(FileLock&& other) noexcept;
  FileLock& operator=(FileLock&& other) noexcept;
  FileLock(const FileLock&) = delete;
  FileLock& operator=(const FileLock&) = delete;
  ~FileLock();

 private:
  int fd_ = -1;
};

}  // namespace pceslam::drivers
