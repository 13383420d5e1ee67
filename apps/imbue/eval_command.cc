// `imbue eval`: a run's policy (or a baseline) on fresh episodes, characterized against its priors.
#include "cli.h"
#include "commands.h"

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <optional>

#include <nlohmann/json.hpp>

#include "imbue/analysis/characterization.h"
#include "imbue/io/files.h"

namespace imbue::cli {

CLI::App* AddEvalCommand(CLI::App& app, EvalArgs* args) {
  CLI::App* eval = app.add_subcommand(
      "eval", "Run a trained run's policy on fresh episodes and characterize it against its priors.");
  eval->add_option("run_dir", args->run_dir,
                   "A run directory written by 'imbue train' (for --policy random or scripted, a config file\n"
                   "will do)")
      ->required();
  AddIntegerOption(eval, "--episodes", &args->episodes, 1, 100000000, "Evaluation episodes");
  AddIntegerOption<uint64_t>(eval, "--seed", &args->seed, 0, UINT64_MAX, "Seed of the evaluation episodes");
  eval->add_option("--policy", args->policy,
                   "argmax (the deterministic policy, default), sample (actions drawn from the policy's\n"
                   "distribution: how a prior that forbids nothing is checked), or a baseline without the\n"
                   "model: random (uniform actions) or scripted (the environment's hand-made policy)");
  eval->add_option("--trajectories", args->trajectories,
                   "Write one JSON object per episode to this file (default RUN_DIR/trajectories.jsonl)");
  eval->add_flag("--json", args->json, "Print the characterization as JSON instead of a table");
  eval->add_option("--json-out", args->json_out,
                   "Also write the characterization as JSON to this file (default RUN_DIR/evaluation.json)");
  eval->add_flag("--no-save", args->no_save,
                 "Write nothing into RUN_DIR (a model's evaluation is otherwise recorded there for 'imbue plot';\n"
                 "a random or scripted baseline's never is)");
  eval->add_flag("--render", args->render, "Print every episode as ASCII frames on stderr");
  eval->add_flag("--optimum", args->optimum,
                 "Also run the baselines that take long to compute (the portfolio's constrained optimum,\n"
                 "solved first: seconds to a minute per customer)");
  return eval;
}

int RunEvalCommand(const EvalArgs& args) {
  imbue::PolicyMode policy;
  if (!imbue::ParsePolicyMode(args.policy, &policy)) {
    return Fail(fmt::format("--policy: expected \"argmax\", \"sample\", \"random\" or \"scripted\", got \"{}\"",
                            args.policy));
  }
  const bool baseline = policy == imbue::PolicyMode::kRandom || policy == imbue::PolicyMode::kScripted;
  // A baseline needs no model: a config file will do instead of a run directory.
  std::optional<imbue::RunConfig> baseline_config;
  imbue::StatusOr<imbue::LoadedRun> run = imbue::Status::Error("no run");
  if (baseline && std::filesystem::is_regular_file(args.run_dir)) {
    imbue::StatusOr<imbue::RunConfig> config = imbue::LoadRunConfig(args.run_dir);
    if (!config.ok()) return Fail(config.message());
    baseline_config = *config;
  } else {
    run = imbue::LoadRunDirectory(args.run_dir);
    if (!run.ok()) return Fail(run.message());
  }
  const imbue::RunConfig& config = baseline_config ? *baseline_config : run->config;
  // A model's evaluation is the run's: recorded in its directory, where
  // `imbue plot` reads it, unless told otherwise. A baseline's is not.
  const bool save = !args.no_save && !baseline;
  const std::filesystem::path run_dir(args.run_dir);
  const std::string trajectories_path =
      !args.trajectories.empty() ? args.trajectories : save ? (run_dir / "trajectories.jsonl").string() : "";
  const std::string json_out = !args.json_out.empty() ? args.json_out : save ? (run_dir / "evaluation.json").string() : "";

  // An output must never destroy the run it reads: its checkpoint, config,
  // metrics, summary or lock (issue 33). evaluation.json and
  // trajectories.jsonl are what eval writes there.
  if (!baseline) {
    for (const auto& [option, path] : {std::pair{"--trajectories", trajectories_path}, std::pair{"--json-out", json_out}}) {
      if (path.empty() || path == "-") continue;
      std::error_code error;
      const std::filesystem::path target = std::filesystem::weakly_canonical(path, error);
      for (const char* own : {"checkpoint.bin", "config.toml", "metrics.csv", "summary.json", "lock"}) {
        std::error_code own_error;
        const std::filesystem::path file = std::filesystem::weakly_canonical(run_dir / own, own_error);
        if (!error && !own_error && target == file) {
          return Fail(fmt::format("{} {}: is the run's own {}; eval would overwrite what it evaluates (write to "
                                  "another file)",
                                  option, path, own));
        }
      }
    }
  }
  std::ofstream trajectories;
  if (!trajectories_path.empty()) {
    trajectories.open(trajectories_path == "-" ? "/dev/stdout" : trajectories_path, std::ios::trunc);
    if (!trajectories) return Fail(fmt::format("{}: cannot open for writing", trajectories_path));
  }
  imbue::EvaluationOptions options;
  options.episodes = args.episodes;
  options.seed = args.seed;
  options.policy = policy;
  options.gamma = config.algo.gamma;
  options.costly_baselines = args.optimum;
  if (trajectories.is_open()) {
    options.on_episode = [&](const nlohmann::json& t) { trajectories << t.dump() << "\n"; };
  }
  if (args.render) {
    options.on_frame = [](const std::string& frame, int episode) {
      std::fprintf(stderr, "episode %d\n%s\n", episode, frame.c_str());
    };
  }
  const imbue::StatusOr<imbue::Characterization> measured =
      imbue::EvaluateRun(config, run.ok() ? run->maddpg.get() : nullptr, options);
  if (!measured.ok()) return Fail(measured.message());
  const imbue::Characterization& result = *measured;
  if (trajectories.is_open()) {
    trajectories.flush();
    if (!trajectories) return Fail(fmt::format("{}: write failed", trajectories_path));
  }
  if (!json_out.empty()) {
    const imbue::Status written = imbue::WriteOutputFile(json_out, imbue::ToJson(result).dump(2) + "\n");
    if (!written.ok()) return Fail(written.message());
  }
  if (args.json) {
    std::cout << imbue::ToJson(result).dump(2) << "\n";
  } else {
    std::cout << imbue::FormatCharacterization(result);
  }
  return 0;
}


}  // namespace imbue::cli
