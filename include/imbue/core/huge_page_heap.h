#pragma once

// The command line's heap on transparent huge pages.
//
// A paper-dual process touches about 85 MB: the networks' parameters,
// gradients, Adam moments, targets and bf16 packs, the batch activations. On
// 4 KB pages that is 20,000 first-touch page faults, and in a virtual machine
// each costs microseconds: 0.2 s of a 2.3 s, 60-iteration process. On 2 MB
// pages it is under a thousand. Where the kernel gives huge pages only on
// request (transparent_hugepage "madvise", common), nothing asks for them:
// glibc neither advises its heap nor aligns its large chunks.
//
// ReserveHeapOnHugePages grows the main heap by `bytes` of address space once,
// up front, and advises all of it for huge pages. malloc serves the main
// thread's chunks from the heap's free top while they fit, and is set not to
// hand freed space back (given back and grown again, the heap would come
// back without the advice) and to map only chunks of 32 MB and more. Worker threads keep their own arenas:
// with one arena for all (M_ARENA_MAX=1) paper-dual's process measured slower
// (2.25 against 2.11 s, medians of 6), its two agent threads first-touching
// the same heap. Untouched pages cost nothing, so the
// reservation is address space, not memory. Allocation addresses change,
// results do not: no computation depends on where its arrays lie.
//
// It changes process-wide malloc settings, so it belongs to a program's main
// (the command line's), not to a library a host program loads.

#include <cstddef>

namespace imbue {

// The heap range given the advice.
struct HugePageHeap {
  const char* begin = nullptr;
  const char* end = nullptr;
  size_t size() const { return static_cast<size_t>(end - begin); }
};

// Grows and advises the heap as above; an empty range, and malloc left as it
// was, where the kernel has transparent huge pages off ("never") or none, or
// the environment sets IMBUE_HUGE_PAGES=0. A heap that cannot grow (a
// sanitizer's allocator, a limit on the address space) leaves an empty or
// shorter range; the settings stay, and cost nothing.
HugePageHeap ReserveHeapOnHugePages(size_t bytes);

}  // namespace imbue
