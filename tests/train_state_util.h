#pragma once
// Helpers for the checkpoint and resume tests: small configs from the presets,
// bit-for-bit comparisons of training states, logs and iteration metrics that
// say where two of them first differ, and run-directory snapshots.

#include <cstring>
#include <functional>
#include <filesystem>
#include <map>
#include <sstream>
#include <string>
#include <type_traits>
#include <utility>
#include <vector>

#include <Eigen/Core>
#include <gtest/gtest.h>

#include "imbue/config/config.h"
#include "imbue/env/grid/grid_navigation.h"
#include "imbue/io/coding.h"
#include "imbue/train/checkpoint.h"
#include "imbue/train/state.h"
#include "imbue/train/trainer.h"
#include "test_util.h"

namespace imbue::testing {

// configs/<preset> with small networks, a small replay and a short run, then
// `extra` (applied last, so it can change any of those).
inline RunConfig SmallPreset(const std::string& preset, const std::vector<ConfigOverride>& extra = {}) {
  std::vector<ConfigOverride> overrides = {
      {"algo.hidden_width", "8"},           {"replay.capacity", "512"},
      {"algo.batch_size", "32"},            {"train.steps_per_iteration", "16"},
      {"train.iterations", "12"},           {"train.test_interval", "4"},
      {"train.test_episodes", "2"},
  };
  overrides.insert(overrides.end(), extra.begin(), extra.end());
  StatusOr<RunConfig> loaded = LoadRunConfig(std::string(IMBUE_SOURCE_DIR) + "/configs/" + preset, overrides);
  if (!loaded.ok()) {
    ADD_FAILURE() << preset << ": " << loaded.message();
    return RunConfig{};
  }
  return *std::move(loaded);
}

template <class T>
  requires std::is_arithmetic_v<T>
bool SameBits(T a, T b) {
  return std::memcmp(&a, &b, sizeof(T)) == 0;
}

template <class Derived>
bool SameBits(const Eigen::MatrixBase<Derived>& a, const Eigen::MatrixBase<Derived>& b) {
  using Scalar = typename Derived::Scalar;
  return a.rows() == b.rows() && a.cols() == b.cols() &&
         (a.size() == 0 ||
          std::memcmp(a.derived().data(), b.derived().data(), sizeof(Scalar) * static_cast<size_t>(a.size())) == 0);
}

inline bool SameBits(const std::vector<double>& a, const std::vector<double>& b) {
  return a.size() == b.size() && (a.empty() || std::memcmp(a.data(), b.data(), sizeof(double) * a.size()) == 0);
}

inline bool SameRng(const RngState& a, const RngState& b) {
  return std::memcmp(a.words, b.words, sizeof(a.words)) == 0 && SameBits(a.spare_normal, b.spare_normal) &&
         a.has_spare_normal == b.has_spare_normal;
}

inline bool SameEnv(const GridState& a, const GridState& b) {
  if (!SameRng(a.rng, b.rng) || a.poses != b.poses || a.destinations != b.destinations || a.arrived != b.arrived ||
      a.step_count != b.step_count || a.rewards.size() != b.rewards.size()) {
    return false;
  }
  return a.rewards.empty() || std::memcmp(a.rewards.data(), b.rewards.data(), sizeof(float) * a.rewards.size()) == 0;
}

// The two grid states a grid run's TrainerState holds in `environments` (the
// training environment's, then the testing environment's), read as the grid
// reads them; a test failure if they do not decode to exactly those bytes.
inline std::pair<GridState, GridState> DecodeGridStates(const TrainerState& state) {
  EXPECT_EQ(state.env_kind, "grid");
  ByteReader in(state.environments, state.environments_offset, "environments");
  GridState train = ReadGridState(in, "the training environment");
  GridState test = ReadGridState(in, "the testing environment");
  const Status finished = in.Finish();
  EXPECT_TRUE(finished.ok()) << finished.message();
  return {std::move(train), std::move(test)};
}

// Writes two grid states back into state.environments, as the grid's Save does.
inline void EncodeGridStates(TrainerState& state, const GridState& train, const GridState& test) {
  ByteWriter out;
  WriteGridState(train, out);
  WriteGridState(test, out);
  state.environments = std::move(out.bytes());
}

// Every field of two trainer states, bit for bit.
inline ::testing::AssertionResult SameState(const TrainerState& a, const TrainerState& b) {
  if (a.networks.size() != b.networks.size()) {
    return ::testing::AssertionFailure() << a.networks.size() << " vs " << b.networks.size() << " networks";
  }
  for (size_t k = 0; k < a.networks.size(); ++k) {
    if (!(a.networks[k].shape == b.networks[k].shape)) {
      return ::testing::AssertionFailure() << NetworkName(k) << ": shapes differ";
    }
    if (!SameBits(a.networks[k].parameters, b.networks[k].parameters)) {
      return ::testing::AssertionFailure() << NetworkName(k) << ": parameters differ";
    }
  }
  if (a.optimizers.size() != b.optimizers.size()) {
    return ::testing::AssertionFailure() << a.optimizers.size() << " vs " << b.optimizers.size() << " optimizers";
  }
  for (size_t k = 0; k < a.optimizers.size(); ++k) {
    const OptimizerState &x = a.optimizers[k], &y = b.optimizers[k];
    if (x.step != y.step) return ::testing::AssertionFailure() << "optimizer " << k << ": step " << x.step << " vs " << y.step;
    if (!SameBits(x.first_moment, y.first_moment)) return ::testing::AssertionFailure() << "optimizer " << k << ": first moment";
    if (!SameBits(x.second_moment, y.second_moment)) return ::testing::AssertionFailure() << "optimizer " << k << ": second moment";
  }
  const ReplayState &r = a.replay, &s = b.replay;
  if (r.capacity != s.capacity || r.size != s.size || r.next != s.next) {
    return ::testing::AssertionFailure() << "replay capacity/size/next " << r.capacity << "/" << r.size << "/" << r.next
                                         << " vs " << s.capacity << "/" << s.size << "/" << s.next;
  }
  if (!SameBits(r.observations, s.observations) || !SameBits(r.actions, s.actions) ||
      !SameBits(r.rewards, s.rewards) || !SameBits(r.next_observations, s.next_observations) ||
      !SameBits(r.next_arrived, s.next_arrived)) {
    return ::testing::AssertionFailure() << "replay contents differ";
  }
  if (!SameRng(a.noise_rng, b.noise_rng)) return ::testing::AssertionFailure() << "exploration generator differs";
  if (!SameRng(a.sample_rng, b.sample_rng)) return ::testing::AssertionFailure() << "sampling generator differs";
  if (a.env_kind != b.env_kind) {
    return ::testing::AssertionFailure() << "environment kind '" << a.env_kind << "' vs '" << b.env_kind << "'";
  }
  if (a.environments != b.environments) {
    // Say which of a grid run's two environments differs.
    if (a.env_kind == "grid") {
      const auto [a_train, a_test] = DecodeGridStates(a);
      const auto [b_train, b_test] = DecodeGridStates(b);
      if (!SameEnv(a_train, b_train)) return ::testing::AssertionFailure() << "training environment differs";
      if (!SameEnv(a_test, b_test)) return ::testing::AssertionFailure() << "testing environment differs";
    }
    return ::testing::AssertionFailure() << "environment bytes differ";
  }
  if (a.iteration != b.iteration || a.env_steps != b.env_steps || a.episodes != b.episodes) {
    return ::testing::AssertionFailure() << "counters " << a.iteration << "/" << a.env_steps << "/" << a.episodes
                                         << " vs " << b.iteration << "/" << b.env_steps << "/" << b.episodes;
  }
  if (!SameBits(a.episode_returns, b.episode_returns)) {
    return ::testing::AssertionFailure() << "running episode returns differ";
  }
  if (!SameBits(a.lambdas, b.lambdas)) return ::testing::AssertionFailure() << "the agents' lambdas differ";
  return ::testing::AssertionSuccess();
}

inline ::testing::AssertionResult SameLog(const RunLog& a, const RunLog& b) {
  if (a.metrics_csv != b.metrics_csv) return ::testing::AssertionFailure() << "metrics text differs";
  if (!SameBits(a.train_returns, b.train_returns)) return ::testing::AssertionFailure() << "train returns differ";
  if (!SameBits(a.last_test_return, b.last_test_return) || !SameBits(a.rollout_seconds, b.rollout_seconds) ||
      !SameBits(a.update_seconds, b.update_seconds) || !SameBits(a.wall_seconds, b.wall_seconds)) {
    return ::testing::AssertionFailure() << "log numbers differ";
  }
  if (a.sessions != b.sessions) return ::testing::AssertionFailure() << "sessions " << a.sessions << " vs " << b.sessions;
  if (a.matmul_kernel != b.matmul_kernel) {
    return ::testing::AssertionFailure() << "kernel " << a.matmul_kernel << " vs " << b.matmul_kernel;
  }
  return ::testing::AssertionSuccess();
}

// Everything an iteration measured but its two timings.
inline ::testing::AssertionResult SameMetrics(const IterationMetrics& a, const IterationMetrics& b) {
  auto fail = [&]() { return ::testing::AssertionFailure() << "iteration " << a.iteration << ": "; };
  if (a.iteration != b.iteration) return fail() << "vs iteration " << b.iteration;
  if (a.env_steps != b.env_steps) return fail() << "env_steps " << a.env_steps << " vs " << b.env_steps;
  if (a.episodes_ended != b.episodes_ended) return fail() << "episodes_ended";
  if (!SameBits(a.train_return, b.train_return)) return fail() << "train_return " << a.train_return << " vs " << b.train_return;
  if (a.test_return.has_value() != b.test_return.has_value() ||
      (a.test_return && !SameBits(*a.test_return, *b.test_return))) {
    return fail() << "test_return";
  }
  if (a.divergence != b.divergence) return fail() << "divergence '" << a.divergence << "' vs '" << b.divergence << "'";
  if (a.agents.size() != b.agents.size()) return fail() << "agent count";
  for (size_t i = 0; i < a.agents.size(); ++i) {
    const AgentUpdateStats &x = a.agents[i], &y = b.agents[i];
    if (!SameBits(x.critic_loss, y.critic_loss) || !SameBits(x.actor_loss, y.actor_loss) ||
        !SameBits(x.regularizer_loss, y.regularizer_loss) || !SameBits(x.mean_action, y.mean_action)) {
      return fail() << "agent " << i << " update statistics differ";
    }
  }
  return ::testing::AssertionSuccess();
}

inline TrainerState Capture(const Trainer& trainer) {
  TrainerState state;
  trainer.CaptureState(&state);
  return state;
}

using DirectorySnapshot = std::map<std::string, std::string>;

// Every file under dir (relative path -> bytes).
inline DirectorySnapshot Snapshot(const std::filesystem::path& dir) {
  DirectorySnapshot files;
  for (const std::filesystem::directory_entry& entry : std::filesystem::recursive_directory_iterator(dir)) {
    if (entry.is_regular_file()) {
      files[std::filesystem::relative(entry.path(), dir).string()] = ReadAll(entry.path().string());
    }
  }
  return files;
}

inline std::vector<std::string> SplitCsvLine(const std::string& line) {
  std::vector<std::string> cells;
  std::stringstream in(line);
  std::string cell;
  while (std::getline(in, cell, ',')) cells.push_back(cell);
  if (!line.empty() && line.back() == ',') cells.push_back("");
  return cells;
}

// metrics.csv without its two timing columns (rollout_seconds, update_seconds),
// which no two runs share.
inline std::string WithoutTimings(const std::string& csv) {
  std::istringstream in(csv);
  std::string line, out;
  bool header = true;
  while (std::getline(in, line)) {
    std::vector<std::string> cells = SplitCsvLine(line);
    EXPECT_GE(cells.size(), 6u) << line;
    if (cells.size() < 6) return out;
    if (header) {
      EXPECT_EQ(cells[4], "rollout_seconds");
      EXPECT_EQ(cells[5], "update_seconds");
      header = false;
    }
    cells.erase(cells.begin() + 4, cells.begin() + 6);
    for (size_t k = 0; k < cells.size(); ++k) out += (k ? "," : "") + cells[k];
    out += "\n";
  }
  return out;
}

// A mutation of the grid states that s.environments codes: f(training, testing).
inline std::function<void(TrainerState&)> OnGrids(std::function<void(GridState& env, GridState& test_env)> f) {
  return [f = std::move(f)](TrainerState& s) {
    auto [env, test_env] = DecodeGridStates(s);
    f(env, test_env);
    EncodeGridStates(s, env, test_env);
  };
}

// Complete lines after the header.
inline int DataRows(const std::string& csv) {
  int lines = 0;
  for (char c : csv) lines += c == '\n';
  return lines > 0 ? lines - 1 : 0;
}

}  // namespace imbue::testing
