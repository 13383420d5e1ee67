#pragma once
// Action-regularized MADDPG: Algorithm 1 of the paper. Per-agent actors mu_i,
// centralized critics Q_i(o_1..o_N, a_1..a_N), target copies of both with soft
// updates, and an actor loss -Q_i + lambda_i R(mu_i, pi0_i) (Eq. multi_agent).

#include <cstdint>
#include <span>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "imbue/algo/contract.h"
#include "imbue/algo/losses.h"
#include "imbue/algo/regularizer.h"
#include "imbue/core/thread_team.h"
#include "imbue/nn/adam.h"
#include "imbue/nn/fused_step.h"
#include "imbue/nn/matmul.h"
#include "imbue/nn/mlp.h"
#include "imbue/replay/replay_buffer.h"

namespace imbue {

enum class OtherActions {
  kCurrentPolicies,  // a_j = mu_j(o_j) for j != i in agent i's actor update: the paper.
  kReplay,           // a_j from the replay batch: Lowe et al.'s MADDPG.
};

const char* OtherActionsName(OtherActions other);
bool ParseOtherActions(const std::string& name, OtherActions* other);

struct AgentSpec {
  std::vector<double> prior;  // pi0_i over the M actions; sums to 1.
  double lambda = 2.0;        // lambda_i; 0 is plain MADDPG. With auto_lambda, its current value.
  // lambda = "auto": the trainer's dual steps move lambda toward the
  // contract's tolerances (algo/contract.h).
  bool auto_lambda = false;
  CharacterContract contract;
};

struct MaddpgConfig {
  double gamma = 0.95;  // Discount; larger looks further ahead, slower to fit.
  double tau = 0.06;    // Soft target update rate; larger tracks faster, less stable.
  RegularizerKind regularizer = RegularizerKind::kBatchMeanL2;
  double kl_floor = 1e-3;  // Prior floor inside the KL: penalty ~ log(1/floor) for pi0_j = 0.
  OtherActions other_actions = OtherActions::kCurrentPolicies;
  int hidden_width = 200;  // Both actor and critic.
  int hidden_layers = 2;
  nn::AdamConfig actor_optimizer = {0.04};
  nn::AdamConfig critic_optimizer = {0.06};
  int batch_size = 256;
  double reward_scale = 1.0;  // Rewards enter the TD target multiplied by this.
  // Threads running the agents' steps side by side. With this or batch_threads
  // above 1, Eigen's own threads (compute.threads) must be 1: nested, four busy
  // threads would share two cores.
  int agent_threads = 1;
  // Threads splitting each update's batch by columns; each sums its part's
  // gradients, so the result is deterministic for a given count but differs in
  // the last bits from other counts. Needs agent_threads = 1.
  int batch_threads = 1;
  double gradient_clip = 0.0;  // Max L2 norm of each network's gradient per step; 0 = no clipping.
  DualLambdaConfig dual;       // The agents with auto_lambda.
  // The kernel and Eigen threads every Act and Update runs with, on the calling
  // thread and the team's (train.matmul, train.threads).
  nn::ComputeSettings compute;
};

// One agent's networks and optimizers.
struct MaddpgAgent {
  AgentSpec spec;
  Eigen::VectorXf prior;
  nn::Mlp actor;
  nn::Mlp critic;
  nn::Mlp target_actor;
  nn::Mlp target_critic;
  nn::Adam actor_optimizer;
  nn::Adam critic_optimizer;
};

// What one update measured for one agent.
struct AgentUpdateStats {
  double critic_loss = 0;
  double actor_loss = 0;
  double regularizer_loss = 0;    // The penalty R before lambda.
  Eigen::VectorXf mean_action;    // Batch mean of mu_i(o_i) [M].
  double lambda = 0;              // The lambda_i this update used.
  // Set when a loss, a gradient or a parameter stopped being finite in this
  // update, naming it ("agent 0 critic gradient"); empty otherwise.
  std::string divergence;
};

// The "within_contract" regularizer's ball around the agent's prior: its
// contract's epsilon, or the smallest weight the prior allows where that is
// less (so no action's probability can go below 0).
double ContractBallRadius(const AgentSpec& spec);

class Maddpg {
 public:
  // observation_sizes: per agent; actor i reads its own, the critics all of
  // them, concatenated agent by agent.
  Maddpg(const MaddpgConfig& config, const std::vector<AgentSpec>& agents, const std::vector<int>& observation_sizes,
         int num_actions, uint64_t seed);
  // Every agent observing observation_size floats.
  Maddpg(const MaddpgConfig& config, const std::vector<AgentSpec>& agents, int observation_size, int num_actions,
         uint64_t seed);

  // The deterministic action distributions mu_i(o_i) for every agent.
  // observations: every agent's, concatenated (MultiAgentEnv::observations())
  // -> distributions [M, N].
  void Act(std::span<const float> observations, Eigen::MatrixXf& distributions);
  // The same from [obs_size, N], one column per agent (equal observation sizes).
  void Act(const Eigen::MatrixXf& observations, Eigen::MatrixXf& distributions) {
    Act(std::span<const float>(observations.data(), static_cast<size_t>(observations.size())), distributions);
  }

  // One update on a batch: for every agent a critic step, an actor step and a
  // soft target update. stats receives one entry per agent.
  void Update(const ReplayBatch& batch, std::vector<AgentUpdateStats>& stats);

  int num_agents() const { return static_cast<int>(agents_.size()); }
  int observation_size(int agent) const { return observation_sizes_[agent]; }
  int observation_offset(int agent) const { return observation_offsets_[agent]; }
  int total_observation_size() const { return total_observation_size_; }
  int num_actions() const { return num_actions_; }
  const MaddpgConfig& config() const { return config_; }
  MaddpgAgent& agent(int i) { return agents_[i]; }
  const MaddpgAgent& agent(int i) const { return agents_[i]; }

  // Every network's shape, in checkpoint order (actor, critic, targets per agent).
  std::vector<nn::Mlp*> Networks();
  std::vector<const nn::Mlp*> Networks() const;

 private:
  // The team's f(i) with this model's compute settings on whichever thread runs it.
  template <class F>
  void ForEachOnTeam(int n, F&& f) {
    agent_team_.ForEach(n, [&](int i) {
      const nn::ScopedCompute compute(config_.compute);
      f(i);
    });
  }

  MaddpgConfig config_;
  std::vector<int> observation_sizes_;
  std::vector<int> observation_offsets_;
  int total_observation_size_ = 0;
  int num_actions_;
  std::vector<MaddpgAgent> agents_;
  ThreadTeam agent_team_;  // Runs the agents' independent steps side by side.

  // One agent's reusable buffers: no allocation once the batch shape is known.
  struct AgentWorkspace {
    Eigen::MatrixXf actions;      // [M, B]
    Eigen::MatrixXf actor_input;  // [N*obs + N*M, B]: o, the other agents' actions, mu_i(o_i).
    Eigen::MatrixXf target_q;     // [1, B]
    Eigen::MatrixXf td_target;    // [1, B]
    Eigen::MatrixXf scratch_a, scratch_b;
    LossScratch<float> loss;
  };

  // The update of every agent on the whole batch, on this thread or the agents' team.
  void UpdateWhole(const ReplayBatch& batch, bool current_actions, std::vector<AgentUpdateStats>& stats);
  // actor_forward_done: the actor's last Forward was mu_i(o_i) on this batch.
  void UpdateAgent(int i, const ReplayBatch& batch, bool actor_forward_done, AgentUpdateStats& stat);
  // Update and UpdateAgent with the batch split by columns into `parts` ranges
  // that run side by side (batch_threads).
  void UpdateSplit(const ReplayBatch& batch, bool current_actions, std::vector<AgentUpdateStats>& stats);
  void UpdateAgentSplit(int i, const ReplayBatch& batch, int parts, AgentUpdateStats& stat);
  // Sums the parts' gradients into network's, weighted by share(p), and takes
  // the optimizer step; guard(finite, what) records a divergence.
  // Then the soft update of target.
  template <class Share, class PartNetwork, class Guard>
  void ApplyGradients(nn::Mlp& network, nn::Adam& optimizer, nn::Mlp& target, int parts, const Share& share,
                      const PartNetwork& part_network, const Guard& guard, const char* gradient_name,
                      const char* parameters_name);

  std::vector<AgentWorkspace> workspaces_;
  Eigen::MatrixXf critic_input_;       // [N*obs + N*M, B]: o, a from the batch.
  Eigen::MatrixXf next_critic_input_;  // [N*obs + N*M, B]: o', mu'(o').
  Eigen::MatrixXf actor_input_;        // [N*obs + N*M, B]: o, the agents' actions for the actor steps.
  struct ActWorkspace {
    Eigen::MatrixXf observation;   // [obs, 1]
    Eigen::MatrixXf distribution;  // [M, 1]
    Eigen::MatrixXf scratch_a, scratch_b;
    nn::Bf16Weights bf16_actor;    // The actor's weights for the "act" role, packed per version.
  };
  std::vector<ActWorkspace> act_workspaces_;

  // One column range of the batch in a split update. Part 0 runs on the
  // agents' own networks; the others on replicas that receive the parameters
  // before each step and give back their gradients.
  struct BatchPart {
    std::vector<nn::Mlp> actors, critics;  // Per agent; empty for part 0.
    AgentWorkspace workspace;
    double critic_loss = 0;
    ActorLossValue actor_loss;
    Eigen::VectorXf action_sum;  // Sum over the part's columns of mu_i(o_i).
  };
  std::vector<BatchPart> parts_;
  std::vector<nn::StepChecks> part_checks_;  // ApplyGradients: per part, its range's checks.
};

}  // namespace imbue
