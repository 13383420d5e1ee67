// The command line's heap on transparent huge pages (core/huge_page_heap.h).
//
// Its own binary: ReserveHeapOnHugePages changes this process's malloc
// settings, which no other test should run under. Sanitizer builds, whose
// allocators take no memory from the heap, skip it.

#include <sys/mman.h>
#include <unistd.h>

#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <sstream>
#include <string>

#include <gtest/gtest.h>

#include "imbue/core/huge_page_heap.h"

namespace imbue {
namespace {

bool TransparentHugePagesOn() {
  std::ifstream mode("/sys/kernel/mm/transparent_hugepage/enabled");
  std::string line;
  return std::getline(mode, line) && line.find("[never]") == std::string::npos;
}

// The VmFlags line of the mapping in /proc/self/smaps that holds `address`.
std::string FlagsOfMappingHolding(const void* address) {
  const auto target = reinterpret_cast<uintptr_t>(address);
  std::ifstream smaps("/proc/self/smaps");
  std::string line;
  bool inside = false;
  while (std::getline(smaps, line)) {
    uintptr_t begin = 0, end = 0;
    char dash = 0;
    std::istringstream header(line);
    if (header >> std::hex >> begin >> dash >> end && dash == '-') {
      inside = begin <= target && target < end;
    } else if (inside && line.rfind("VmFlags:", 0) == 0) {
      return line;
    }
  }
  return "";
}

TEST(HugePageHeap, TurnedOffByTheEnvironmentItLeavesTheHeapAlone) {
  ::setenv("IMBUE_HUGE_PAGES", "0", 1);
  const void* top = sbrk(0);
  const HugePageHeap heap = ReserveHeapOnHugePages(size_t{64} << 20);
  ::unsetenv("IMBUE_HUGE_PAGES");
  EXPECT_EQ(heap.size(), 0u);
  EXPECT_EQ(sbrk(0), top);
}

TEST(HugePageHeap, TheReservedHeapIsAdvisedAndServesTheNextLargeAllocations) {
  if (!TransparentHugePagesOn()) GTEST_SKIP() << "this kernel has transparent huge pages off";
  const size_t reserve = size_t{64} << 20;
  const HugePageHeap heap = ReserveHeapOnHugePages(reserve);
  // The heap grows by the reservation (rounded to pages), from its old top.
  ASSERT_GE(heap.size(), reserve - 2 * static_cast<size_t>(sysconf(_SC_PAGESIZE)));
  EXPECT_GE(static_cast<const char*>(heap.end) + 4096, static_cast<const char*>(sbrk(0)));
  EXPECT_NE(FlagsOfMappingHolding(heap.begin + heap.size() / 2).find(" hg"), std::string::npos)
      << FlagsOfMappingHolding(heap.begin + heap.size() / 2);

  // 8 MB, above glibc's default mmap threshold (128 KB to 32 MB, as it adapts),
  // now comes from the advised heap, not from a mapping of its own.
  const size_t bytes = size_t{8} << 20;
  char* block = static_cast<char*>(std::malloc(bytes));
  ASSERT_NE(block, nullptr);
  std::memset(block, 1, bytes);
  EXPECT_GE(block, heap.begin);
  EXPECT_LE(block + bytes, heap.end);
  // Freed, it stays in the heap: the heap's top is not trimmed away.
  std::free(block);
  EXPECT_GE(static_cast<const void*>(sbrk(0)), static_cast<const void*>(heap.end));
}

}  // namespace
}  // namespace imbue
