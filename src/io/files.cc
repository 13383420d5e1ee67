#include "imbue/io/files.h"

#include <fcntl.h>
#include <sys/file.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstdio>
#include <cstring>
#include <filesystem>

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
  // The directory itself is locked too: deleting the lock file while a run
  // holds it then lets no second writer in, which a lock on the file alone did.
  const int dir_fd = ::open(dir.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (dir_fd < 0) return Status::Error(fmt::format("{}: cannot open the run directory: {}", dir, std::strerror(errno)));
  const auto in_use = [&] {
    // The holder's pid, read without following a link or blocking on a FIFO.
    std::string pid;
    const int fd = ::open(path.c_str(), O_RDONLY | O_NOFOLLOW | O_NONBLOCK | O_CLOEXEC);
    struct stat info {};
    if (fd >= 0 && ::fstat(fd, &info) == 0 && S_ISREG(info.st_mode)) {
      char holder[32] = {};
      const ssize_t n = ::pread(fd, holder, sizeof(holder) - 1, 0);
      if (n > 0) pid = std::string(holder, static_cast<size_t>(n));
    }
    if (fd >= 0) ::close(fd);
    return Status::Error(fmt::format("{}: in use by another imbue process ({}; lock file {}): one process writes a "
                                     "run directory at a time; wait for it to end, or choose another --out",
                                     dir, pid.empty() ? "pid not yet written" : "pid " + pid, path));
  };
  if (::flock(dir_fd, LOCK_EX | LOCK_NB) != 0) {
    const int error = errno;
    ::close(dir_fd);
    if (error == EWOULDBLOCK) return in_use();
    return Status::Error(fmt::format("{}: cannot lock: {}", dir, std::strerror(error)));
  }
  // Never through a symbolic link, never anything but a regular file: a run
  // directory received from someone else must not make imbue truncate a file
  // elsewhere, nor hang on a FIFO.
  const int fd = ::open(path.c_str(), O_RDWR | O_CREAT | O_NOFOLLOW | O_NONBLOCK | O_CLOEXEC, 0644);
  if (fd < 0) {
    const int error = errno;
    ::close(dir_fd);
    return Status::Error(error == ELOOP ? fmt::format("{}: is a symbolic link; a run's lock file must be a regular file "
                                                      "of the run directory (remove it)",
                                                      path)
                                        : fmt::format("{}: cannot open the lock file: {}", path, std::strerror(error)));
  }
  struct stat info {};
  if (::fstat(fd, &info) != 0 || !S_ISREG(info.st_mode)) {
    ::close(fd);
    ::close(dir_fd);
    return Status::Error(fmt::format("{}: is not a regular file; a run's lock file must be one (remove it)", path));
  }
  if (::flock(fd, LOCK_EX | LOCK_NB) != 0) {
    const int error = errno;
    char holder[32] = {};
    const ssize_t n = ::pread(fd, holder, sizeof(holder) - 1, 0);
    ::close(fd);
    ::close(dir_fd);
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
    ::close(dir_fd);
    return failed;
  }
  return std::unique_ptr<RunDirectoryLock>(new RunDirectoryLock(fd, dir_fd));
}

RunDirectoryLock::~RunDirectoryLock() {
  // Emptied before the lock goes: a later holder writes its own pid.
  if (::ftruncate(fd_, 0) != 0) {
    // Nothing to do: a stale pid in a lock nobody holds is harmless.
  }
  ::close(fd_);
  ::close(dir_fd_);
}

Status WriteOutputFile(const std::string& path, std::string_view contents) {
  if (path == "-") {
    std::fwrite(contents.data(), 1, contents.size(), stdout);
    if (std::fflush(stdout) != 0 || std::ferror(stdout)) {
      return Status::Error(fmt::format("standard output: write failed: {}", std::strerror(errno)));
    }
    return OkStatus();
  }
  struct stat info {};
  if (::stat(path.c_str(), &info) == 0 && !S_ISREG(info.st_mode)) {
    if (S_ISDIR(info.st_mode)) return Status::Error(fmt::format("{}: is a directory, not a file to write", path));
    const int fd = ::open(path.c_str(), O_WRONLY | O_CLOEXEC);
    if (fd < 0) return Status::Error(fmt::format("{}: cannot open for writing: {}", path, std::strerror(errno)));
    size_t written = 0;
    while (written < contents.size()) {
      const ssize_t n = ::write(fd, contents.data() + written, contents.size() - written);
      if (n < 0 && errno == EINTR) continue;
      if (n <= 0) {
        const int error = errno;
        ::close(fd);
        return Status::Error(fmt::format("{}: write failed: {}", path, std::strerror(error)));
      }
      written += static_cast<size_t>(n);
    }
    if (::close(fd) != 0) return Status::Error(fmt::format("{}: write failed: {}", path, std::strerror(errno)));
    return OkStatus();
  }
  return WriteFileAtomically(path, contents);
}

StatusOr<std::unique_ptr<AtomicFileWriter>> AtomicFileWriter::Create(const std::string& path) {
  std::string temporary = TemporaryPath(path);
  const int fd = ::open(temporary.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd < 0) return Status::Error(fmt::format("{}: cannot create: {}", temporary, std::strerror(errno)));
  return std::unique_ptr<AtomicFileWriter>(new AtomicFileWriter(path, std::move(temporary), fd));
}

AtomicFileWriter::~AtomicFileWriter() { Abandon(); }

void AtomicFileWriter::Abandon() {
  if (fd_ < 0) return;
  ::close(fd_);
  ::unlink(temporary_.c_str());
  fd_ = -1;
}

void AtomicFileWriter::Append(std::string_view bytes) {
  if (!failure_.ok() || fd_ < 0) return;
  size_t written = 0;
  while (written < bytes.size()) {
    const ssize_t n = ::write(fd_, bytes.data() + written, bytes.size() - written);
    if (n < 0) {
      if (errno == EINTR) continue;
      failure_ = Status::Error(fmt::format("{}: write failed: {}", temporary_, std::strerror(errno)));
      return;
    }
    written += static_cast<size_t>(n);
  }
}

Status AtomicFileWriter::Commit() {
  if (fd_ < 0) return Status::Error(fmt::format("{}: already committed or abandoned", temporary_));
  if (!failure_.ok()) {
    Abandon();
    return failure_;
  }
  const int fd = fd_;
  fd_ = -1;
  // Closed whether or not fsync succeeds: the descriptor is not leaked.
  const bool synced = ::fsync(fd) == 0;
  const int sync_error = errno;
  const bool closed = ::close(fd) == 0;
  if (!synced || !closed) {
    const Status failed = Status::Error(
        fmt::format("{}: {} failed: {}", temporary_, synced ? "close" : "fsync", std::strerror(synced ? errno : sync_error)));
    ::unlink(temporary_.c_str());
    return failed;
  }
  if (::rename(temporary_.c_str(), path_.c_str()) != 0) {
    const Status failed = Status::Error(fmt::format("{}: cannot rename into place: {}", path_, std::strerror(errno)));
    ::unlink(temporary_.c_str());
    return failed;
  }
  const std::string directory = std::filesystem::path(path_).parent_path().string();
  const int dir_fd = ::open(directory.empty() ? "." : directory.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (dir_fd >= 0) {
    ::fsync(dir_fd);
    ::close(dir_fd);
  }
  return OkStatus();
}

Status WriteFileAtomically(const std::string& path, std::string_view contents) {
  StatusOr<std::unique_ptr<AtomicFileWriter>> file = AtomicFileWriter::Create(path);
  if (!file.ok()) return file.status();
  (*file)->Append(contents);
  return (*file)->Commit();
}

StatusOr<std::string> ReadFile(const std::string& path, uint64_t max_bytes) {
  // A directory opens, and reads as an error or as empty: say what it is.
  if (std::filesystem::is_directory(path)) return Status::Error(fmt::format("{}: is a directory, not a file", path));
  // O_NONBLOCK: opening a FIFO with no writer returns at once instead of hanging.
  const int fd = ::open(path.c_str(), O_RDONLY | O_NONBLOCK | O_CLOEXEC);
  if (fd < 0) return Status::Error(fmt::format("{}: cannot open: {}", path, std::strerror(errno)));
  struct stat info {};
  if (::fstat(fd, &info) != 0 || !S_ISREG(info.st_mode)) {
    ::close(fd);
    const char* what = S_ISFIFO(info.st_mode)  ? "a FIFO (named pipe)"
                       : S_ISCHR(info.st_mode) ? "a character device"
                       : S_ISBLK(info.st_mode) ? "a block device"
                       : S_ISSOCK(info.st_mode) ? "a socket"
                                                : "not a regular file";
    return Status::Error(fmt::format("{}: is {}; imbue reads only regular files (copy it to one first)", path, what));
  }
  if (static_cast<uint64_t>(info.st_size) > max_bytes) {
    ::close(fd);
    return Status::Error(fmt::format("{}: {} bytes, more than the {} MiB this file may hold", path,
                                     static_cast<uint64_t>(info.st_size), max_bytes >> 20));
  }
  // Back to blocking reads: a regular file never blocks, and EAGAIN must not end a read early.
  ::fcntl(fd, F_SETFL, ::fcntl(fd, F_GETFL) & ~O_NONBLOCK);
  // Read into a string of the file's size: one allocation and no copy. (A
  // stream into an ostringstream doubled its buffer and then copied it out:
  // about three times a 40 MB checkpoint at the peak.) What a file gains
  // while it is read (or a /proc file, whose size reads as 0) is appended
  // after, up to max_bytes.
  std::string contents;
  contents.resize(static_cast<size_t>(info.st_size));
  size_t size = 0;
  char spill[1 << 16];
  while (true) {
    const bool room = size < contents.size();
    const ssize_t got =
        room ? ::read(fd, contents.data() + size, contents.size() - size) : ::read(fd, spill, sizeof spill);
    if (got < 0) {
      if (errno == EINTR) continue;
      const int error = errno;
      ::close(fd);
      return Status::Error(fmt::format("{}: read failed: {}", path, std::strerror(error)));
    }
    if (got == 0) break;
    if (room) {
      size += static_cast<size_t>(got);
    } else {
      contents.append(spill, static_cast<size_t>(got));
      size = contents.size();
    }
    if (size > max_bytes) {
      ::close(fd);
      return Status::Error(fmt::format("{}: grew past the {} MiB this file may hold while it was read", path,
                                       max_bytes >> 20));
    }
  }
  ::close(fd);
  contents.resize(size);
  return contents;
}

}  // namespace imbue
