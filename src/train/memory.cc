#include "imbue/train/memory.h"

#include <unistd.h>

#include <algorithm>
#include <fstream>
#include <string>

#include <fmt/format.h>

namespace imbue {
namespace {

constexpr double kFloat = sizeof(float);

// Parameters of an MLP: every layer's weights and biases.
double MlpParameters(double input, double hidden, double layers, double output) {
  return input * hidden + hidden + (layers - 1) * (hidden * hidden + hidden) + hidden * output + output;
}

}  // namespace

double MemoryEstimate::total_bytes() const {
  double total = 0;
  for (const MemoryPart& part : parts) total += part.bytes;
  return total;
}

const MemoryPart& MemoryEstimate::largest() const {
  return *std::max_element(parts.begin(), parts.end(),
                           [](const MemoryPart& a, const MemoryPart& b) { return a.bytes < b.bytes; });
}

MemoryEstimate EstimateTrainingMemory(const RunConfig& config) {
  const EnvSpec& spec = config.env_spec();
  const double n = config.num_agents();
  const double m = spec.num_actions;
  double observations = 0;  // Summed over agents.
  double actor_parameters = 0;
  const double h = config.algo.hidden_width;
  const double layers = config.algo.hidden_layers;
  for (int size : spec.observation_sizes) {
    observations += size;
    actor_parameters += MlpParameters(size, h, layers, m);
  }
  const double critic_input = observations + n * m;
  const double critic_parameters = n * MlpParameters(critic_input, h, layers, 1);
  const double parameters = actor_parameters + critic_parameters;  // Over all agents, online networks only.
  const double batch = config.algo.batch_size;
  const double capacity = config.replay_capacity;
  const double replicas = config.algo.batch_threads - 1;
  // One replay column: observations, actions, rewards, next observations, next arrived.
  const double transition = 2 * observations + n * m + 2 * n;

  MemoryEstimate estimate;
  estimate.parts.push_back({"networks (actors, critics and their targets)", "algo.hidden_width", 2 * parameters * kFloat});
  // Two Adam moments, the gradient, and the update's copy of it (clipping, the batch parts' sum).
  estimate.parts.push_back({"optimizer moments and gradients", "algo.hidden_width", 4 * parameters * kFloat});
  if (replicas > 0) {
    estimate.parts.push_back(
        {"batch-thread network replicas and their gradients", "train.batch_threads", replicas * 2 * parameters * kFloat});
  }
  // On the bf16 kernel the fused step leaves every network's weights packed
  // for its batch products (nn::Bf16ProductPacks), half a float per weight
  // and pack: an online network W for the forward pass and W^T for the input
  // gradient, a target, which only infers, W. The batch split's steps leave
  // no packs.
  double pack_bytes = 0;
  if (ResolveMatmulKernel(config.train) == nn::MatmulKernel::kBf16 && replicas == 0) {
    const bool forward = nn::Includes(config.train.bf16_products, nn::ProductRole::kForward);
    const bool input_gradient = nn::Includes(config.train.bf16_products, nn::ProductRole::kInputGradient);
    const double packs_per_weight = (forward + input_gradient) + forward;  // online, then target
    pack_bytes = parameters * packs_per_weight * kFloat / 2;
    if (pack_bytes > 0) estimate.parts.push_back({"bf16 packs of the networks' weights", "train.matmul", pack_bytes});
  }
  estimate.parts.push_back({"replay buffer", "replay.capacity", capacity * transition * kFloat});
  // The sampled batch, the three critic-input matrices, each agent's
  // workspace (its own actor input among them) and every network's cached
  // activations and their gradients.
  // (batch_threads split the columns, so the parts together hold one batch.)
  // Target networks only infer, through the workspace's scratch; the online
  // actor and critic keep each layer's activations and their gradients.
  const double per_column = transition + 3 * critic_input + n * (m + critic_input + 2 + 2 * h) + n * 2 * layers * h * 2;
  estimate.parts.push_back({"update batch and activations", "algo.batch_size", batch * per_column * kFloat});
  // Training writes its checkpoints from its own memory (a 1 MiB buffer
  // aside); a resume holds the parsed copy of one beside the trainer it is
  // restored into (and, before the trainer exists, the file's bytes too).
  // The copy is freed before the first update makes the bf16 packs, so only
  // what it holds beyond them adds to the peak.
  const double state = 2 * parameters + 2 * parameters + capacity * transition;
  if (state * kFloat > pack_bytes) {
    estimate.parts.push_back({pack_bytes > 0 ? "checkpoint read back on resume (its parsed copy, less the bf16 packs)"
                                             : "checkpoint read back on resume (its parsed copy)",
                              capacity * transition > 4 * parameters ? "replay.capacity" : "algo.hidden_width",
                              state * kFloat - pack_bytes});
  }
  return estimate;
}

double MachineMemoryBytes() {
  double bytes = static_cast<double>(::sysconf(_SC_PHYS_PAGES)) * static_cast<double>(::sysconf(_SC_PAGE_SIZE));
  // A container's limit (cgroup v2, then v1); "max" or absent means none.
  for (const char* path : {"/sys/fs/cgroup/memory.max", "/sys/fs/cgroup/memory/memory.limit_in_bytes"}) {
    std::ifstream file(path);
    std::string text;
    if (file >> text && !text.empty() && std::all_of(text.begin(), text.end(), ::isdigit)) {
      const double limit = std::stod(text);
      if (limit > 0 && limit < bytes) bytes = limit;
    }
  }
  return bytes;
}

std::string FormatBytes(double bytes) {
  const char* units[] = {"B", "KiB", "MiB", "GiB", "TiB", "PiB", "EiB"};
  int unit = 0;
  while (bytes >= 1024 && unit < 6) {
    bytes /= 1024;
    ++unit;
  }
  return unit == 0 ? fmt::format("{:.0f} B", bytes) : fmt::format("{:.{}f} {}", bytes, bytes < 10 ? 1 : 0, units[unit]);
}

std::string DescribeMemory(const MemoryEstimate& estimate) {
  std::vector<MemoryPart> parts = estimate.parts;
  std::stable_sort(parts.begin(), parts.end(), [](const MemoryPart& a, const MemoryPart& b) { return a.bytes > b.bytes; });
  std::string out = fmt::format("memory: about {} at the peak, of this machine's {}\n", FormatBytes(estimate.total_bytes()),
                                FormatBytes(MachineMemoryBytes()));
  for (const MemoryPart& part : parts) {
    out += fmt::format("  {:>9}  {} ({})\n", FormatBytes(part.bytes), part.what, part.key);
  }
  return out;
}

Status CheckMemoryFits(const RunConfig& config) {
  const MemoryEstimate estimate = EstimateTrainingMemory(config);
  const double machine = MachineMemoryBytes();
  if (estimate.total_bytes() <= machine) return OkStatus();
  const MemoryPart& largest = estimate.largest();
  return Status::Error(fmt::format(
      "'{}': this config needs about {} of memory, more than this machine's {}; the largest part is the {} ({}), "
      "sized by '{}': lower it (see 'imbue train CONFIG --dry-run' for the whole estimate)",
      largest.key, FormatBytes(estimate.total_bytes()), FormatBytes(machine), largest.what,
      FormatBytes(largest.bytes), largest.key));
}

}  // namespace imbue
