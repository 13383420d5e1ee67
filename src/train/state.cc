#include "imbue/train/state.h"

#include <cmath>

#include <fmt/format.h>

namespace imbue {

std::string NetworkName(size_t k) {
  static constexpr const char* kRoles[4] = {"actor", "critic", "target actor", "target critic"};
  return fmt::format("agent {} {}", k / 4, kRoles[k % 4]);
}

bool AllFinite(const float* values, Eigen::Index count) {
  for (Eigen::Index j = 0; j < count; ++j) {
    if (!std::isfinite(values[j])) return false;
  }
  return true;
}

MatrixView ViewOf(const Eigen::MatrixXf& matrix) { return {matrix.data(), matrix.rows(), matrix.cols()}; }

std::vector<NetworkStateView> ViewOf(const std::vector<NetworkState>& networks) {
  std::vector<NetworkStateView> views;
  views.reserve(networks.size());
  for (const NetworkState& network : networks) {
    views.push_back({network.shape, FloatsOf(network.parameters)});
  }
  return views;
}

TrainerStateView ViewOf(const TrainerState& state) {
  TrainerStateView view;
  view.networks = ViewOf(state.networks);
  for (const OptimizerState& adam : state.optimizers) {
    view.optimizers.push_back({adam.step, FloatsOf(adam.first_moment), FloatsOf(adam.second_moment)});
  }
  const ReplayState& replay = state.replay;
  view.replay = {replay.capacity,          replay.size,          replay.next,
                 ViewOf(replay.observations), ViewOf(replay.actions), ViewOf(replay.rewards),
                 ViewOf(replay.next_observations), ViewOf(replay.next_arrived)};
  view.noise_rng = state.noise_rng;
  view.sample_rng = state.sample_rng;
  view.env_kind = state.env_kind;
  view.environments = state.environments;
  view.environments_offset = state.environments_offset;
  view.iteration = state.iteration;
  view.env_steps = state.env_steps;
  view.episodes = state.episodes;
  view.episode_returns = state.episode_returns;
  view.lambdas = state.lambdas;
  return view;
}

Status CheckNetworksFit(const std::vector<NetworkStateView>& stored, const std::vector<nn::Mlp*>& networks) {
  if (stored.size() != networks.size()) {
    return Status::Error(fmt::format("holds {} networks, the config describes {} ({} agents x 4)", stored.size(),
                         networks.size(), networks.size() / 4));
  }
  for (size_t k = 0; k < networks.size(); ++k) {
    const nn::MlpShape& want = networks[k]->shape();
    const nn::MlpShape& have = stored[k].shape;
    const auto have_parameters = static_cast<Eigen::Index>(stored[k].parameters.size());
    if (!(have == want) || have_parameters != networks[k]->num_parameters()) {
      return Status::Error(fmt::format(
          "architecture mismatch: {} is {}->{}x{}->{} ({} parameters) in the checkpoint, the config describes "
          "{}->{}x{}->{} ({} parameters)",
          NetworkName(k), have.input, have.hidden_layers, have.hidden_width, have.output,
          have_parameters, want.input, want.hidden_layers, want.hidden_width, want.output,
          networks[k]->num_parameters()));
    }
    if (!AllFinite(stored[k].parameters.data(), have_parameters)) {
      return Status::Error(fmt::format("{} holds a non-finite parameter", NetworkName(k)));
    }
  }
  return OkStatus();
}

}  // namespace imbue
