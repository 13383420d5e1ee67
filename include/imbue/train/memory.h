#pragma once
// The memory a training run needs, estimated from its config alone before
// anything is allocated, so that a config that cannot fit is refused naming
// the key that sizes it rather than ending in std::bad_alloc or the kernel's
// OOM killer hours in. The estimate covers what grows with the config
// (networks, optimizer moments, replay, update buffers, the checkpoint a
// resume reads back); the binary's own few tens of MB are not in it. Its accuracy is
// measured against peak resident memory in tests/memory_test.cc.

#include <string>
#include <vector>

#include "imbue/config/config.h"
#include "imbue/core/status.h"

namespace imbue {

struct MemoryPart {
  std::string what;  // "replay buffer"
  std::string key;   // The config key that sizes it: "replay.capacity".
  double bytes = 0;
};

struct MemoryEstimate {
  std::vector<MemoryPart> parts;
  double total_bytes() const;
  const MemoryPart& largest() const;
};

// The peak of a training run (and of eval, which restores the same state).
MemoryEstimate EstimateTrainingMemory(const RunConfig& config);

// What this process may use: physical memory, or the cgroup's limit where it
// is lower.
double MachineMemoryBytes();

// An error naming the largest part's key when the estimate exceeds
// MachineMemoryBytes().
Status CheckMemoryFits(const RunConfig& config);

// "1.5 GiB", "320 MiB", "12 KiB".
std::string FormatBytes(double bytes);

// One line per part, largest first, and the total against the machine's.
std::string DescribeMemory(const MemoryEstimate& estimate);

}  // namespace imbue
