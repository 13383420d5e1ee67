#include "imbue/env/registry.h"

#include <deque>
#include <mutex>

#include <fmt/format.h>

#include "imbue/env/grid/grid_config.h"
#include "imbue/env/portfolio/portfolio_config.h"
#include "imbue/env/spread/spread_config.h"

namespace imbue {
namespace {

struct Registry {
  std::mutex mutex;
  std::deque<EnvKind> kinds;  // A deque: pointers to its entries stay valid as kinds are added.
};

Registry& TheRegistry() {
  // The built-in environments: one line each.
  static Registry registry{{}, {GridEnvKind(), SpreadEnvKind(), PortfolioEnvKind()}};
  return registry;
}

}  // namespace

Status RegisterEnvKind(EnvKind kind) {
  Registry& registry = TheRegistry();
  std::lock_guard lock(registry.mutex);
  for (const EnvKind& existing : registry.kinds) {
    if (existing.name == kind.name) {
      return Status::Error(fmt::format("environment kind \"{}\" is already registered", kind.name));
    }
  }
  if (kind.name.empty() || !kind.read) return Status::Error("an environment kind needs a name and a reader");
  registry.kinds.push_back(std::move(kind));
  return OkStatus();
}

const EnvKind* FindEnvKind(const std::string& name) {
  Registry& registry = TheRegistry();
  std::lock_guard lock(registry.mutex);
  for (const EnvKind& kind : registry.kinds) {
    if (kind.name == name) return &kind;
  }
  return nullptr;
}

std::vector<std::string> EnvKindNames() {
  Registry& registry = TheRegistry();
  std::lock_guard lock(registry.mutex);
  std::vector<std::string> names;
  for (const EnvKind& kind : registry.kinds) names.push_back(kind.name);
  return names;
}

}  // namespace imbue
