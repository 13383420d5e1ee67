// `imbue inspect`: a checkpoint verified, its counters and its sections' sizes and digests.
#include "cli.h"
#include "commands.h"

#include <filesystem>
#include <iostream>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "imbue/train/checkpoint.h"

namespace imbue::cli {

CLI::App* AddInspectCommand(CLI::App& app, InspectArgs* args) {
  CLI::App* inspect = app.add_subcommand(
      "inspect", "Verify a checkpoint and show what it holds: counters, and each section's size and digest.");
  inspect->add_option("path", args->path, "A checkpoint file, or a run directory")->required();
  inspect->add_flag("--json", args->json, "Print as JSON");
  return inspect;
}

// What a checkpoint holds: its sections with their digests (equal digests mean
// equal contents, which is how resumed runs are compared) and its counters.
int RunInspectCommand(const InspectArgs& args) {
  namespace fs = std::filesystem;
  const bool run_dir = fs::is_directory(args.path);
  const std::string path = run_dir ? (fs::path(args.path) / "checkpoint.bin").string() : args.path;
  imbue::Checkpoint checkpoint;
  const imbue::Status loaded = imbue::LoadCheckpoint(path, &checkpoint);
  if (!loaded.ok()) return Fail(loaded.message());
  // Checked as resume and eval check it: against the run's config.toml where
  // there is one, against its own CONF section where the file stands alone.
  const std::string config_path = run_dir ? (fs::path(args.path) / "config.toml").string() : path + " (CONF)";
  const imbue::StatusOr<imbue::RunConfig> config =
      run_dir ? imbue::LoadRunDirectoryConfig(args.path) : imbue::CheckpointConfig(checkpoint, path);
  if (!config.ok()) return Fail(config.message());
  const auto restored = imbue::RestoreCheckedTrainer(*config, config_path, checkpoint, path);
  if (!restored.ok()) return Fail(restored.message());
  const imbue::TrainerState& t = checkpoint.trainer;
  nlohmann::json sections = nlohmann::json::array();
  for (const imbue::CheckpointSection& s : checkpoint.sections) {
    sections.push_back({{"tag", s.tag}, {"offset", s.offset}, {"bytes", s.length},
                        {"digest", fmt::format("{:016x}", s.digest)}});
  }
  const nlohmann::json report = {
      {"file", path},
      {"format_version", checkpoint.format_version},
      {"env", t.env_kind},
      {"iteration", t.iteration},
      {"env_steps", t.env_steps},
      {"episodes", t.episodes},
      {"sessions", checkpoint.log.sessions},
      // The kernel its sessions computed on ("mixed" where they differed; empty before format 5).
      {"matmul_kernel", checkpoint.log.matmul_kernel},
      {"networks", t.networks.size()},
      {"replay_size", t.replay.size},
      {"sections", sections},
  };
  if (args.json) {
    std::cout << report.dump(2) << "\n";
    return 0;
  }
  std::cout << fmt::format("{}: imbue checkpoint, format version {}, environment \"{}\"\n", path,
                           checkpoint.format_version, t.env_kind);
  std::cout << fmt::format("  iteration {}, {} environment steps, {} episodes, {} session(s), {}\n", t.iteration,
                           t.env_steps, t.episodes, checkpoint.log.sessions,
                           checkpoint.log.matmul_kernel.empty() ? std::string("kernel not recorded")
                                                                : "products on " + checkpoint.log.matmul_kernel);
  std::cout << fmt::format("  {} networks, {} optimizers, {} transitions in the replay buffer\n", t.networks.size(),
                           t.optimizers.size(), t.replay.size);
  std::cout << "  section      offset        bytes  digest\n";
  for (const imbue::CheckpointSection& s : checkpoint.sections) {
    std::cout << fmt::format("  {:<7} {:>11} {:>12}  {:016x}\n", s.tag, s.offset, s.length, s.digest);
  }
  return 0;
}


}  // namespace imbue::cli
