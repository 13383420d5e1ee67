#pragma once
// The spread environment's [env] table (kind = "spread"): local_ratio
// (default 0.5, in [0, 1]), max_cycles (default 25, 1..10000) and version
// (3 or 2; a table without it reads as 2, the dynamics of every run written
// before the key, and ToToml always writes it); the agent and landmark count
// is the number of [[agents]] tables. Every other key is rejected.
// docs/environments/spread.md has the details.

#include <memory>

#include "imbue/env/env.h"
#include "imbue/env/spread/spread.h"

namespace imbue {

class SpreadDefinition final : public EnvDefinition {
 public:
  explicit SpreadDefinition(const SpreadConfig& config) : config_(config), spec_(SpreadSpec(config)) {}
  std::string_view kind() const override { return "spread"; }
  const EnvSpec& spec() const override { return spec_; }
  std::string ToToml() const override;
  std::unique_ptr<MultiAgentEnv> Make() const override;
  std::unique_ptr<EpisodeAnalyzer> MakeAnalyzer(const AnalysisContext& context) const override;
  // Each agent heads for its landmark under the least-total-distance
  // assignment (src/env/spread/spread_scripted.cc).
  ScriptedPolicy MakeScriptedPolicy() const override;
  // SpreadObservationBounds over max_cycles steps (1 at the reset).
  Status ObservationBounds(bool at_reset, std::vector<double>* lo, std::vector<double>* hi,
                           std::string* source) const override;
  const SpreadConfig& config() const { return config_; }

 private:
  SpreadConfig config_;
  EnvSpec spec_;
};

// The evaluation hooks (src/env/spread/spread_analysis.cc): per episode the
// trajectory's exact positions, velocities and rewards at every step; per
// agent its collisions per episode and the episode-level mean final distance
// from each landmark to its nearest agent.
std::unique_ptr<EpisodeAnalyzer> MakeSpreadAnalyzer(const SpreadConfig& config);

// The registration of kind "spread".
EnvKind SpreadEnvKind();

// The settings of a definition of kind "spread"; nullptr for any other kind.
const SpreadConfig* SpreadConfigOf(const EnvDefinition& definition);

}  // namespace imbue
