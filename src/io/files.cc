#include "imbue/io/files.h"

#include <fcntl.h>
#include <sys/file.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <sstream>

#include <fmt/format.h>

namespace imbue {

std::string TemporaryPath(const std::string& path) { return fmt::format("{}.tmp.{}", path, ::getpid()); }

void RemoveStaleTemporaryFiles(const std::string& dir, const std::vector<std::string>& names) {
  namespace fs = std::filesystem;
  std::error_code ec;
  for (fs::directory_iterator it(dir, ec), end; !ec && it != end; it.increment(ec)) {
    const std::string file = it->path().filename().string();
    for (const std::string& name : names) {
      const std::string stem = name + ".tmp";
      if (file == stem || file.rfind(stem + ".", 0) == 0) {
        std::error_code ignored;
        fs::remove(it->path(), ignored);
      }
    }
  }
}

StatusOr<std::unique_ptr<RunDirectoryLock>> RunDirectoryLock::Acquire(const std::string& dir) {
  const std::string path = (std::filesystem::path(dir) / "lock").string();
  const int fd = ::open(path.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0644);
  if (fd < 0) return Status::Error(fmt::format("{}: cannot open the lock file: {}", path, std::strerror(errno)));
  if (::flock(fd, LOCK_EX | LOCK_NB) != 0) {
    const int error = errno;
    char holder[32] = {};
    const ssize_t n = ::pread(fd, holder, sizeof(holder) - 1, 0);
    ::close(fd);
    if (error != EWOULDBLOCK) {
      return Status::Error(fmt::format("{}: cannot lock: {}", path, std::strerror(error)));
    }
    const std::string pid = n > 0 ? std::string(holder, static_cast<size_t>(n)) : std::string();
    return Status::Error(fmt::format("{}: in use by another imbue process ({}; lock file {}): one process writes a "
                                     "run directory at a time; wait for it to end, or choose another --out",
                                     dir, pid.empty() ? "pid not yet written" : "pid " + pid, path));
  }
  const std::string pid = std::to_string(::getpid());
  if (::ftruncate(fd, 0) != 0 || ::pwrite(fd, pid.data(), pid.size(), 0) != static_cast<ssize_t>(pid.size())) {
    const Status failed = Status::Error(fmt::format("{}: cannot write the lock file: {}", path, std::strerror(errno)));
    ::close(fd);
    return failed;
  }
  return std::unique_ptr<RunDirectoryLock>(new RunDirectoryLock(fd));
}

RunDirectoryLock::~RunDirectoryLock() {
  // Emptied before the lock goes: a later holder writes its own pid.
  if (::ftruncate(fd_, 0) != 0) {
    // Nothing to do: a stale pid in a lock nobody holds is harmless.
  }
  ::close(fd_);
}

Status WriteFileAtomically(const std::string& path, std::string_view contents) {
  const std::string temporary = TemporaryPath(path);
  const int fd = ::open(temporary.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd < 0) {
    return Status::Error(fmt::format("{}: cannot create: {}", temporary, std::strerror(errno)));
  }
  size_t written = 0;
  while (written < contents.size()) {
    const ssize_t n = ::write(fd, contents.data() + written, contents.size() - written);
    if (n < 0) {
      if (errno == EINTR) continue;
      const Status failed = Status::Error(fmt::format("{}: write failed: {}", temporary, std::strerror(errno)));
      ::close(fd);
      ::unlink(temporary.c_str());
      return failed;
    }
    written += static_cast<size_t>(n);
  }
  if (::fsync(fd) != 0 || ::close(fd) != 0) {
    const Status failed = Status::Error(fmt::format("{}: fsync failed: {}", temporary, std::strerror(errno)));
    ::unlink(temporary.c_str());
    return failed;
  }
  if (::rename(temporary.c_str(), path.c_str()) != 0) {
    const Status failed = Status::Error(fmt::format("{}: cannot rename into place: {}", path, std::strerror(errno)));
    ::unlink(temporary.c_str());
    return failed;
  }
  const std::string directory = std::filesystem::path(path).parent_path().string();
  const int dir_fd = ::open(directory.empty() ? "." : directory.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (dir_fd >= 0) {
    ::fsync(dir_fd);
    ::close(dir_fd);
  }
  return OkStatus();
}

StatusOr<std::string> ReadFile(const std::string& path) {
  // An ifstream opens a directory and reads it as empty: say what it is.
  if (std::filesystem::is_directory(path)) return Status::Error(fmt::format("{}: is a directory, not a file", path));
  std::ifstream file(path, std::ios::binary);
  if (!file) return Status::Error(fmt::format("{}: cannot open: {}", path, std::strerror(errno)));
  std::ostringstream buffer;
  buffer << file.rdbuf();
  if (file.bad()) return Status::Error(fmt::format("{}: read failed", path));
  return buffer.str();
}

}  // namespace imbue
