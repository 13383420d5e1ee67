#include "imbue/core/huge_page_heap.h"

#include <malloc.h>
#include <sys/mman.h>
#include <unistd.h>

#include <algorithm>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <string>

namespace imbue {
namespace {

// Whether the kernel hands out transparent huge pages, on request or always.
bool KernelHasTransparentHugePages() {
  std::ifstream mode("/sys/kernel/mm/transparent_hugepage/enabled");
  std::string line;
  if (!std::getline(mode, line)) return false;
  return line.find("[never]") == std::string::npos;
}

bool TurnedOffByEnvironment() {
  const char* value = std::getenv("IMBUE_HUGE_PAGES");
  return value != nullptr && std::strcmp(value, "0") == 0;
}

// glibc's largest mmap threshold on a 64-bit system (HEAP_MAX_SIZE / 2).
// malloc serves a chunk from the heap's free top whenever it fits; past the
// reservation, chunks below this grow the heap rather than map their own.
constexpr int kLargestMmapThreshold = 32 << 20;
// glibc's default M_TOP_PAD.
constexpr int kDefaultTopPad = 128 << 10;

}  // namespace

HugePageHeap ReserveHeapOnHugePages(size_t bytes) {
  if (bytes == 0 || TurnedOffByEnvironment() || !KernelHasTransparentHugePages()) return {};
  mallopt(M_MMAP_THRESHOLD, kLargestMmapThreshold);
  // Freed space at the heap's top stays: trimmed and grown again, it would
  // come back without the advice.
  mallopt(M_TRIM_THRESHOLD, INT32_MAX);
  const uintptr_t page = static_cast<uintptr_t>(sysconf(_SC_PAGESIZE));
  const auto before = reinterpret_cast<uintptr_t>(sbrk(0));
  // A probe larger than the free space at the top (a few KB this early)
  // grows the heap by itself and the pad: `bytes` in all. It is carved from
  // the start of that free space, so the reservation starts at it.
  const size_t probe_bytes = std::min<size_t>(bytes, size_t{1} << 20);
  mallopt(M_TOP_PAD, static_cast<int>(std::min<size_t>(bytes - probe_bytes, INT32_MAX)));
  // volatile: a malloc freed unused may be elided.
  char* volatile probe = static_cast<char*>(std::malloc(probe_bytes));
  const auto start = reinterpret_cast<uintptr_t>(probe);
  std::free(probe);
  mallopt(M_TOP_PAD, kDefaultTopPad);
  const auto after = reinterpret_cast<uintptr_t>(sbrk(0));
  // Grown by sbrk, the probe lies below the new top; anything else (no
  // growth, a mapping of its own) leaves the heap as it was.
  if (before == static_cast<uintptr_t>(-1) || after <= before || start == 0 || start >= after ||
      start + probe_bytes > after) {
    return {};
  }
  // From the page that holds the probe's start: what lies below it in that
  // page is in use, and stays on small pages until the kernel collapses them.
  const uintptr_t begin = start / page * page;
  const uintptr_t end = after / page * page;
  if (end <= begin || madvise(reinterpret_cast<void*>(begin), end - begin, MADV_HUGEPAGE) != 0) return {};
  return {reinterpret_cast<const char*>(begin), reinterpret_cast<const char*>(end)};
}

}  // namespace imbue
