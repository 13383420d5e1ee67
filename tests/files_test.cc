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

TEST(ReadFile, ReadsAPipeAndAFileWhoseSizeTheKernelGivesAsZero) {
  // /proc reports a size of 0 for files that hold text.
  const StatusOr<std::string> status = ReadFile("/proc/self/status");
  ASSERT_TRUE(status.ok()) << status.message();
  EXPECT_NE(status->find("Name:"), std::string::npos);

  TempDir dir;
  const std::string fifo = dir / "fifo";
  ASSERT_EQ(::mkfifo(fifo.c_str(), 0600), 0);
  const std::string bytes = RandomBytes(300'000, 7);  // More than a pipe holds: read while written.
  std::thread writer([&] { std::ofstream(fifo, std::ios::binary) << bytes; });
  const StatusOr<std::string> read = ReadFile(fifo);
  writer.join();
  ASSERT_TRUE(read.ok()) << read.message();
  EXPECT_EQ(*read, bytes);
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
