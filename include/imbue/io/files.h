#pragma once
// Durable file writes: a temporary file beside the target, fsync, rename over
// the target, fsync of the directory. A crash at any moment leaves either the
// old file or the new one, never a torn one.

#include <memory>
#include <string>
#include <string_view>
#include <vector>

#include "imbue/core/status.h"

namespace imbue {

// On failure the Status names the file; no temporary file is left behind.
Status WriteFileAtomically(const std::string& path, std::string_view contents);

// A command's output file: "-" is stdout; an existing path that is not a
// regular file (a device, a FIFO) is written as a stream, never renamed
// over; anything else atomically. Every write is checked: a full device is
// an error naming the path, never a silent success.
Status WriteOutputFile(const std::string& path, std::string_view contents);

// WriteFileAtomically for contents written piece by piece, too large to be
// held whole: Append as they come, then Commit. Until Commit succeeds the
// target keeps its old contents; destroyed uncommitted, the temporary goes.
class AtomicFileWriter {
 public:
  // Creates the temporary file, or says why it cannot.
  static StatusOr<std::unique_ptr<AtomicFileWriter>> Create(const std::string& path);
  ~AtomicFileWriter();
  AtomicFileWriter(const AtomicFileWriter&) = delete;
  AtomicFileWriter& operator=(const AtomicFileWriter&) = delete;

  // The first failure is kept (later appends do nothing) and Commit returns it.
  void Append(std::string_view bytes);
  // fsync, rename over the target, fsync of the directory.
  Status Commit();

 private:
  AtomicFileWriter(std::string path, std::string temporary, int fd)
      : path_(std::move(path)), temporary_(std::move(temporary)), fd_(fd) {}
  void Abandon();  // Closes and removes the temporary file.
  std::string path_;
  std::string temporary_;
  int fd_;
  Status failure_;
};

// The temporary file WriteFileAtomically writes path through: path.tmp.PID, so
// that two processes never write the same one.
std::string TemporaryPath(const std::string& path);

// Removes the temporary files of earlier processes beside each of names in dir
// (NAME.tmp, as binaries before the pid was named wrote, and NAME.tmp.PID).
// Only safe while holding dir's RunDirectoryLock: then none is being written.
void RemoveStaleTemporaryFiles(const std::string& dir, const std::vector<std::string>& names);

// A run directory is written by one process at a time: an exclusive flock(2) on
// DIR/lock, held while the object lives. The kernel drops the lock when the
// process dies, however it dies, so a killed run never leaves it stuck. The
// holder's pid is written into the file for the refusal to name; it is emptied
// on release, so that a command that changed nothing leaves the file as it was.
class RunDirectoryLock {
 public:
  // The lock, or an error naming the directory and the holder's pid.
  static StatusOr<std::unique_ptr<RunDirectoryLock>> Acquire(const std::string& dir);
  ~RunDirectoryLock();
  RunDirectoryLock(const RunDirectoryLock&) = delete;
  RunDirectoryLock& operator=(const RunDirectoryLock&) = delete;

 private:
  RunDirectoryLock(int fd, int dir_fd) : fd_(fd), dir_fd_(dir_fd) {}
  int fd_;      // RUN_DIR/lock, locked, holding the pid.
  int dir_fd_;  // RUN_DIR, locked.
};

// A whole file, or a Status naming the file.
// The one rule for every reader (issue 33): a regular file (a FIFO, a
// device or a socket is refused at once, never read: one hung, /dev/zero was
// read until memory ran out), opened without blocking, at most max_bytes,
// and every message naming the file.
inline constexpr uint64_t kMaxReadBytes = uint64_t{64} << 30;    // A checkpoint of a very wide run.
inline constexpr uint64_t kMaxConfigBytes = uint64_t{16} << 20;  // A config, a sweep file, a run's JSON.
StatusOr<std::string> ReadFile(const std::string& path, uint64_t max_bytes = kMaxReadBytes);

}  // namespace imbue
