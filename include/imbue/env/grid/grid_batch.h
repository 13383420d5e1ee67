#pragma once
// The grid's batch (env/env_batch.h): K copies of one grid whose state lies
// side by side, one array per field, stepped by the grid's own rules
// (StartGridEpisode, StepGridAgents, WriteGridObservationsAs in
// grid_navigation.h) straight into the vector environment's blocks. Copy k
// gives bit for bit what a GridNavigation given copy k's seed and actions
// gives.
#include <memory>

#include "imbue/env/env_batch.h"
#include "imbue/env/grid/grid_navigation.h"

namespace imbue {

std::unique_ptr<EnvBatch> MakeGridBatch(const GridConfig& config, const EnvBatchBlocks& blocks);

}  // namespace imbue
