// `imbue oracle`: what a config's reward makes optimal for its priors, where the environment has an oracle.
#include "cli.h"
#include "commands.h"

#include <iostream>

namespace imbue::cli {

CLI::App* AddOracleCommand(CLI::App& app, OracleArgs* args) {
  CLI::App* oracle = app.add_subcommand(
      "oracle", "What a config's reward makes optimal for its priors, where the environment has an oracle\n"
                "(the grid: per destination, the constrained shortest path against the return-optimal one).");
  oracle->add_option("config", args->config_path, "The TOML config")->required();
  oracle->add_option("--set", args->sets, "Override a config key, as for train")->take_all();
  return oracle;
}

// What the config's reward makes optimal, as the environment's oracle says.
int RunOracleCommand(const OracleArgs& args) {
  const imbue::StatusOr<imbue::RunConfig> config = LoadWithOverrides(args.config_path, args.sets);
  if (!config.ok()) return Fail(config.message());
  imbue::AnalysisContext context;
  context.gamma = config->algo.gamma;
  for (const imbue::AgentSpec& agent : config->agents) {
    context.priors.push_back(agent.prior);
    context.mean_policy_tolerances.push_back(agent.contract.max_mean_policy_tv);
  }
  const imbue::StatusOr<std::string> report = config->env->OracleReport(context);
  if (!report.ok()) return Fail(report.message());
  std::cout << *report;
  return 0;
}


}  // namespace imbue::cli
