#include "imbue/env/spread/spread_config.h"

#include "imbue/io/table_reader.h"

namespace imbue {
namespace {

SpreadConfig ReadSpreadConfig(TableReader& reader, int num_agents) {
  SpreadConfig config;
  config.num_agents = num_agents;
  reader.Real("local_ratio", &config.local_ratio, 0.0, 1.0);
  reader.Int("max_cycles", &config.max_cycles, 1, 10000);
  // Absent, the table is one from before the key (a run directory's
  // config.toml): those ran v2's integration. ToToml always writes it.
  config.version = spread::kUnstatedVersion;
  reader.Int("version", &config.version, 2, spread::kLatestVersion);
  return config;
}

}  // namespace

std::string SpreadDefinition::ToToml() const {
  return "local_ratio = " + TomlReal(config_.local_ratio) + "\nmax_cycles = " + std::to_string(config_.max_cycles) +
         "\nversion = " + std::to_string(config_.version) + "\n";
}

std::unique_ptr<MultiAgentEnv> SpreadDefinition::Make() const { return std::make_unique<SpreadEnv>(config_); }

std::unique_ptr<EpisodeAnalyzer> SpreadDefinition::MakeAnalyzer(const AnalysisContext&) const {
  return MakeSpreadAnalyzer(config_);
}

Status SpreadDefinition::ObservationBounds(bool at_reset, std::vector<double>* lo, std::vector<double>* hi,
                                           std::string* source) const {
  SpreadObservationBounds(config_, at_reset ? 1 : config_.max_cycles, lo, hi);
  *source = at_reset ? "spread's observations at an episode's reset (SpreadObservationBounds, 1 step)"
                     : fmt::format("every observation spread's rules allow within an episode of {} steps "
                                   "(SpreadObservationBounds; the plane itself is unbounded)",
                                   config_.max_cycles);
  return OkStatus();
}

EnvKind SpreadEnvKind() {
  EnvKind kind = {"spread", "PettingZoo's simple_spread_v3: N agents cover N landmarks without colliding (MPE physics)",
                  [](TableReader& reader, int num_agents) -> std::shared_ptr<const EnvDefinition> {
                    return std::make_shared<SpreadDefinition>(ReadSpreadConfig(reader, num_agents));
                  }};
  kind.default_agents = 3;  // PettingZoo's simple_spread_v3 default N.
  kind.new_env_toml = "version = 3\n";
  return kind;
}

const SpreadConfig* SpreadConfigOf(const EnvDefinition& definition) {
  const auto* spread = dynamic_cast<const SpreadDefinition*>(&definition);
  return spread != nullptr ? &spread->config() : nullptr;
}

}  // namespace imbue
