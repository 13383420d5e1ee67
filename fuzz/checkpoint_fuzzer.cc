// libFuzzer target for the checkpoint loader, the path `train --resume` takes:
// ParseCheckpoint must reject malformed bytes with a message, and
// Trainer::RestoreState must reject, leaving the trainer as it was, any parsed
// state that does not fit the config. A state it accepts must be exactly what
// the trainer then holds (captured back, it serializes to the same bytes), and
// training must go on from it without crashing; NaNs are allowed.

#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <string_view>

#include "imbue/config/config.h"
#include "imbue/train/checkpoint.h"
#include "imbue/train/trainer.h"

namespace {

imbue::RunConfig config;    // fuzz/checkpoint-fuzz.toml, which the corpus was trained with.
std::string fresh_state;    // A new trainer's state, serialized: what a failed restore must leave.

[[noreturn]] void Fail(const std::string& what) {
  std::fprintf(stderr, "checkpoint_fuzzer: %s\n", what.c_str());
  std::abort();
}

std::string Serialized(const imbue::Trainer& trainer, const imbue::Checkpoint& like) {
  imbue::Checkpoint checkpoint;
  checkpoint.config_toml = like.config_toml;
  checkpoint.log = like.log;
  trainer.CaptureState(&checkpoint.trainer);
  return imbue::SerializeCheckpoint(checkpoint);
}

size_t FirstDifference(const std::string& a, const std::string& b) {
  size_t k = 0;
  while (k < a.size() && k < b.size() && a[k] == b[k]) ++k;
  return k;
}

}  // namespace

extern "C" int LLVMFuzzerInitialize(int*, char***) {
  const imbue::StatusOr<imbue::RunConfig> loaded = imbue::LoadRunConfig(IMBUE_FUZZ_CONFIG);
  if (!loaded.ok()) {
    std::fprintf(stderr, "checkpoint_fuzzer: %s\n", loaded.message().c_str());
    std::exit(1);
  }
  config = *loaded;
  fresh_state = Serialized(imbue::Trainer(config), imbue::Checkpoint{});
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string_view bytes(reinterpret_cast<const char*>(data), size);
  imbue::Checkpoint checkpoint;
  const imbue::Status verified = imbue::ParseCheckpoint(bytes, &checkpoint);
  if (!verified.ok() && verified.message().empty()) Fail("rejected without a message");

  // Mutated bytes almost never keep a valid checksum: parse once more without
  // it, so that the section parsers and RestoreState see them too.
  checkpoint = {};
  const imbue::Status parsed_status = imbue::ParseCheckpoint(bytes, &checkpoint, /*verify_checksum=*/false);
  if (!parsed_status.ok()) {
    if (parsed_status.message().empty()) Fail("rejected without a message (checksum not verified)");
    return 0;
  }
  imbue::Trainer trainer(config);
  const imbue::Status restore = trainer.RestoreState(checkpoint.trainer);
  if (!restore.ok()) {
    if (restore.message().empty()) Fail("RestoreState failed without a message");
    if (Serialized(trainer, imbue::Checkpoint{}) != fresh_state) {
      Fail("a failed RestoreState changed the trainer: " + restore.message());
    }
    return 0;
  }
  const std::string restored = Serialized(trainer, checkpoint);
  // A format older than 6 holds no lambdas: every one was the config's,
  // which is what the restored trainer holds and writes.
  if (checkpoint.trainer.lambdas.empty()) {
    for (const imbue::AgentSpec& agent : config.agents) checkpoint.trainer.lambdas.push_back(agent.lambda);
  }
  const std::string parsed = imbue::SerializeCheckpoint(checkpoint);
  if (restored != parsed) {
    Fail("the restored state serializes differently from the parsed one: first difference at byte " +
         std::to_string(FirstDifference(restored, parsed)) + " of " + std::to_string(parsed.size()));
  }
  trainer.RunIteration();
  return 0;
}
