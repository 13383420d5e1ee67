// imbue: train agents whose behaviour follows a prior by design, and measure
// whether it does.
//
//   imbue train CONFIG.toml [--set key=value]... [--out RUN_DIR]
//   imbue eval RUN_DIR [--episodes N] [--seed S] [--trajectories FILE.jsonl] [--json] [--render]

#include <cstdio>
#include <fstream>
#include <iostream>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>
#include <fmt/format.h>

#include "imbue/analysis/characterization.h"
#include "imbue/config/config.h"
#include "imbue/train/run.h"

namespace {

constexpr int kBadInput = 2;

int Fail(const std::string& message) {
  std::fprintf(stderr, "imbue: error: %s\n", message.c_str());
  return kBadInput;
}

struct TrainArgs {
  std::string config_path;
  std::vector<std::string> sets;
  std::string out;
  bool quiet = false;
  bool force = false;
  bool dry_run = false;
};

struct EvalArgs {
  std::string run_dir;
  int episodes = 1000;
  uint64_t seed = 12345;
  std::string trajectories;
  bool json = false;
  bool render = false;
};

int RunTrain(const TrainArgs& args) {
  std::vector<imbue::ConfigOverride> overrides;
  for (const std::string& text : args.sets) {
    std::string error;
    auto parsed = imbue::ParseOverride(text, &error);
    if (!parsed) return Fail(error);
    overrides.push_back(*parsed);
  }
  imbue::ConfigResult loaded = imbue::LoadRunConfig(args.config_path, overrides);
  if (!loaded.config) return Fail(loaded.error);
  const imbue::RunConfig& config = *loaded.config;
  if (args.dry_run) {
    std::cout << imbue::RunConfigToToml(config);
    return 0;
  }
  const std::string run_dir = args.out.empty() ? fmt::format("runs/{}-seed{}", config.name, config.seed) : args.out;
  std::string error;
  imbue::TrainOptions options;
  options.progress = !args.quiet;
  options.overwrite = args.force;
  if (!imbue::TrainToDirectory(config, run_dir, options, &error)) return Fail(error);
  std::fprintf(stderr, "trained %s: outputs in %s (config.toml, metrics.csv, checkpoint.bin, summary.json)\n",
               config.name.c_str(), run_dir.c_str());
  return 0;
}

int RunEval(const EvalArgs& args) {
  std::string error;
  auto run = imbue::LoadRunDirectory(args.run_dir, &error);
  if (!run) return Fail(error);

  std::ofstream trajectories;
  if (!args.trajectories.empty()) {
    trajectories.open(args.trajectories, std::ios::trunc);
    if (!trajectories) return Fail(fmt::format("{}: cannot open for writing", args.trajectories));
  }
  imbue::EvaluationOptions options;
  options.episodes = args.episodes;
  options.seed = args.seed;
  if (trajectories.is_open()) {
    options.on_episode = [&](const imbue::EpisodeTrajectory& t) { trajectories << imbue::ToJson(t).dump() << "\n"; };
  }
  if (args.render) {
    options.on_frame = [](const imbue::GridNavigation& env, int episode) {
      std::fprintf(stderr, "episode %d\n%s\n", episode, imbue::RenderAscii(env).c_str());
    };
  }
  const imbue::Characterization result = imbue::Characterize(*run->maddpg, run->config.env, options);
  if (trajectories.is_open()) {
    trajectories.flush();
    if (!trajectories) return Fail(fmt::format("{}: write failed", args.trajectories));
  }
  if (args.json) {
    std::cout << imbue::ToJson(result).dump(2) << "\n";
  } else {
    std::cout << imbue::FormatCharacterization(result);
  }
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{
      "imbue: multi-agent DDPG whose actors are regularized toward a prior over actions,\n"
      "so that each agent's behaviour is characterized by design (e.g. 'never turn left').\n\n"
      "Quick start:\n"
      "  imbue train configs/paper-single.toml --out runs/single\n"
      "  imbue eval runs/single --trajectories runs/single/trajectories.jsonl"};
  app.require_subcommand(1);

  TrainArgs train_args;
  CLI::App* train = app.add_subcommand("train", "Train agents from a TOML config into a run directory.");
  train->add_option("config", train_args.config_path, "The TOML config, e.g. configs/paper-single.toml")
      ->required();
  train->add_option("--set", train_args.sets,
                    "Override a config key by its dotted path, e.g. --set train.iterations=100,\n"
                    "--set seed=3, --set env.observation=full, --set agents[0].prior=[0,0.6,0.4]")
      ->take_all();
  train->add_option("--out", train_args.out, "Run directory (default: runs/NAME-seedSEED)");
  train->add_flag("--quiet,-q", train_args.quiet, "No progress line");
  train->add_flag("--force", train_args.force, "Overwrite a run directory that already holds a trained run");
  train->add_flag("--dry-run", train_args.dry_run, "Validate and print the resolved config; train nothing");

  EvalArgs eval_args;
  CLI::App* eval = app.add_subcommand(
      "eval", "Run the deterministic policy of a trained run and characterize it against its prior.");
  eval->add_option("run_dir", eval_args.run_dir, "A run directory written by 'imbue train'")->required();
  eval->add_option("--episodes", eval_args.episodes, "Evaluation episodes")->check(CLI::Range(1, 100000000));
  eval->add_option("--seed", eval_args.seed, "Seed of the evaluation episodes' destinations");
  eval->add_option("--trajectories", eval_args.trajectories, "Write one JSON object per episode to this file");
  eval->add_flag("--json", eval_args.json, "Print the characterization as JSON");
  eval->add_flag("--render", eval_args.render, "Print every episode as ASCII frames on stderr");

  try {
    app.parse(argc, argv);
  } catch (const CLI::CallForHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForAllHelp& e) {
    return app.exit(e);
  } catch (const CLI::ParseError& e) {
    app.exit(e);
    return kBadInput;
  }
  if (train->parsed()) return RunTrain(train_args);
  return RunEval(eval_args);
}
