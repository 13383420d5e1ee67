// ReadFile: a whole file, whatever the kernel says of its size.

#include <sys/stat.h>

#include <fstream>
#include <random>
#include <string>
#include <thread>

#include <gtest/gtest.h>

#include "imbue/io/files.h"
#include "test_util.h"

namespace imbue {
namespace {

using imbue::testing::TempDir;

std::string RandomBytes(size_t count, unsigned seed) {
  std::mt19937 generator(seed);
  std::string bytes(count, '\0');
  for (char& byte : bytes) byte = static_cast<char>(generator());
  return bytes;
}

TEST(ReadFile, ReturnsEveryByteOfARegularFile) {
  TempDir dir;
  // Sizes at and around the reads' 64 KB spill buffer, and a checkpoint's few MB.
  for (const size_t size : {size_t{0}, size_t{1}, size_t{65535}, size_t{65536}, size_t{65537}, size_t{3'000'001}}) {
    const std::string path = dir / ("file-" + std::to_string(size));
    const std::string bytes = RandomBytes(size, static_cast<unsigned>(size));
    std::ofstream(path, std::ios::binary) << bytes;
    const StatusOr<std::string> read = ReadFile(path);
    ASSERT_TRUE(read.ok()) << read.message();
    EXPECT_EQ(*read, bytes) << size << " bytes";
  }
}

TEST(ReadFile, ReadsAFileWhoseSizeTheKernelGivesAsZeroAndRefusesPipesAndDevicesAtOnce) {
  // /proc reports a size of 0 for files that hold text.
  const StatusOr<std::string> status = ReadFile("/proc/self/status");
  ASSERT_TRUE(status.ok()) << status.message();
  EXPECT_NE(status->find("Name:"), std::string::npos);

  // Issue 33, class 6: a FIFO with no writer hung the reader; /dev/zero was
  // read until memory ran out. Both are refused at once, naming the file.
  TempDir dir;
  const std::string fifo = dir / "fifo";
  ASSERT_EQ(::mkfifo(fifo.c_str(), 0600), 0);
  const StatusOr<std::string> from_fifo = ReadFile(fifo);
  ASSERT_FALSE(from_fifo.ok());
  EXPECT_NE(from_fifo.message().find(fifo + ": is a FIFO"), std::string::npos) << from_fifo.message();
  const StatusOr<std::string> zero = ReadFile("/dev/zero");
  ASSERT_FALSE(zero.ok());
  EXPECT_NE(zero.message().find("/dev/zero: is a character device"), std::string::npos) << zero.message();
  // And a regular file above the reader's cap is refused by its size.
  const std::string big = dir / "big.toml";
  std::ofstream(big, std::ios::binary) << std::string(2048, 'x');
  const StatusOr<std::string> capped = ReadFile(big, 1024);
  ASSERT_FALSE(capped.ok());
  EXPECT_NE(capped.message().find("2048 bytes"), std::string::npos) << capped.message();
}

// Issue 33, class 4: a run directory received from someone else cannot make
// imbue truncate a file elsewhere, and the lock holds while its file is deleted.
TEST(RunDirectoryLock, RefusesALockFileThatIsASymbolicLinkOrNotARegularFileAndTouchesNothing) {
  TempDir dir;
  const std::string victim = dir / "victim.txt";
  std::ofstream(victim) << "precious";
  const std::string run = dir / "run";
  ASSERT_TRUE(std::filesystem::create_directory(run));
  std::filesystem::create_symlink(victim, run + "/lock");
  StatusOr<std::unique_ptr<RunDirectoryLock>> lock = RunDirectoryLock::Acquire(run);
  ASSERT_FALSE(lock.ok());
  EXPECT_NE(lock.message().find("symbolic link"), std::string::npos) << lock.message();
  std::ifstream in(victim);
  std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  EXPECT_EQ(text, "precious");

  const std::string fifo_run = dir / "fifo-run";
  ASSERT_TRUE(std::filesystem::create_directory(fifo_run));
  ASSERT_EQ(::mkfifo((fifo_run + "/lock").c_str(), 0600), 0);
  lock = RunDirectoryLock::Acquire(fifo_run);  // Returns at once: the open does not block.
  ASSERT_FALSE(lock.ok());
  EXPECT_NE(lock.message().find("not a regular file"), std::string::npos) << lock.message();
}

TEST(RunDirectoryLock, DeletingTheLockFileLetsNoSecondWriterIn) {
  TempDir dir;
  const std::string run = dir / "run";
  ASSERT_TRUE(std::filesystem::create_directory(run));
  StatusOr<std::unique_ptr<RunDirectoryLock>> first = RunDirectoryLock::Acquire(run);
  ASSERT_TRUE(first.ok()) << first.message();
  ASSERT_TRUE(std::filesystem::remove(run + "/lock"));
  // flock is per open file description: a second Acquire in this process
  // conflicts exactly as another process's would.
  const StatusOr<std::unique_ptr<RunDirectoryLock>> second = RunDirectoryLock::Acquire(run);
  ASSERT_FALSE(second.ok());
  EXPECT_NE(second.message().find("in use by another imbue process"), std::string::npos) << second.message();
  first->reset();
  EXPECT_TRUE(RunDirectoryLock::Acquire(run).ok()) << "released with its holder";
}

TEST(ReadFile, NamesTheFileItCannotRead) {
  TempDir dir;
  const StatusOr<std::string> missing = ReadFile(dir / "absent.toml");
  ASSERT_FALSE(missing.ok());
  EXPECT_NE(missing.message().find(dir / "absent.toml"), std::string::npos) << missing.message();
  EXPECT_NE(missing.message().find("cannot open"), std::string::npos) << missing.message();
  const StatusOr<std::string> directory = ReadFile(dir.path().string());
  ASSERT_FALSE(directory.ok());
  EXPECT_NE(directory.message().find("is a directory"), std::string::npos) << directory.message();
}

}  // namespace
}  // namespace imbue
