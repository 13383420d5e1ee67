// `imbue certify RUN_DIR`: whether each agent's forbidden actions stay below
// delta in every state (imbue/analysis/certify.h, docs/certify.md).
#include "cli.h"
#include "commands.h"

#include <algorithm>
#include <charconv>
#include <cstdio>
#include <filesystem>
#include <iostream>
#include <string_view>
#include <vector>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "imbue/analysis/certify.h"
#include "imbue/env/grid/grid_config.h"
#include "imbue/io/files.h"
#include "imbue/train/run.h"

namespace imbue::cli {
namespace {

bool ParseDouble(std::string_view text, double* value) {
  const char* end = text.data() + text.size();
  const std::from_chars_result parsed = std::from_chars(text.data(), end, *value);
  return parsed.ec == std::errc() && parsed.ptr == end;
}

// --box: "episode" or "start" (the environment's own bounds over a whole
// episode, or at its reset: EnvDefinition::ObservationBounds), a JSON file
// {"lo": [...], "hi": [...]}, or "LO:HI,LO:HI,..." (one pair per observation
// dimension, or one pair for all of them).
Status ReadBox(const std::string& text, const RunConfig& config, int dims, ObservationBox* box, std::string* source) {
  std::vector<double> lo, hi;
  if (text.empty() || text == "episode" || text == "start") {
    const Status bounds = config.env->ObservationBounds(text == "start", &lo, &hi, source);
    if (!bounds.ok()) {
      return Status::Error(bounds.message() + ": give the box with --box FILE.json or --box LO:HI,LO:HI,...");
    }
  } else if (std::filesystem::is_regular_file(text)) {
    const StatusOr<std::string> contents = ReadFile(text);
    if (!contents.ok()) return Status::Error(contents.message());
    const nlohmann::json parsed = nlohmann::json::parse(*contents, nullptr, /*allow_exceptions=*/false);
    if (!parsed.is_object() || !parsed.contains("lo") || !parsed.contains("hi") || !parsed["lo"].is_array() ||
        !parsed["hi"].is_array()) {
      return Status::Error(fmt::format("--box {}: expected a JSON object with arrays \"lo\" and \"hi\"", text));
    }
    for (const auto& v : parsed["lo"]) {
      if (!v.is_number()) return Status::Error(fmt::format("--box {}: \"lo\" holds a non-number", text));
      lo.push_back(v.get<double>());
    }
    for (const auto& v : parsed["hi"]) {
      if (!v.is_number()) return Status::Error(fmt::format("--box {}: \"hi\" holds a non-number", text));
      hi.push_back(v.get<double>());
    }
    *source = "the file " + text;
  } else {
    std::string_view rest = text;
    while (!rest.empty()) {
      const size_t comma = rest.find(',');
      const std::string_view item = rest.substr(0, comma);
      rest = comma == std::string_view::npos ? std::string_view() : rest.substr(comma + 1);
      const size_t colon = item.find(':');
      double l = 0, h = 0;
      if (colon == std::string_view::npos || !ParseDouble(item.substr(0, colon), &l) ||
          !ParseDouble(item.substr(colon + 1), &h)) {
        return Status::Error(fmt::format("--box: \"{}\" is not LO:HI (nor episode, start or a file)", item));
      }
      lo.push_back(l);
      hi.push_back(h);
    }
    if (lo.size() == 1) {
      lo.assign(dims, lo[0]);
      hi.assign(dims, hi[0]);
    }
    *source = "the command line";
  }
  if (static_cast<int>(lo.size()) != dims || static_cast<int>(hi.size()) != dims) {
    return Status::Error(
        fmt::format("--box: {} lower and {} upper bounds, the observation has {}", lo.size(), hi.size(), dims));
  }
  try {
    *box = FloatBox(lo, hi);
  } catch (const std::invalid_argument& e) {
    return Status::Error(fmt::format("--box: {}", e.what()));
  }
  return Status();
}

int Report(const nlohmann::json& json, const std::string& text, const CertifyArgs& args, bool all_certified) {
  if (!args.json_out.empty()) {
    const Status written = WriteFileAtomically(args.json_out, json.dump(2) + "\n");
    if (!written.ok()) return Fail(written.message());
  }
  if (args.json) {
    std::cout << json.dump(2) << "\n";
  } else {
    std::cout << text;
  }
  return all_certified ? 0 : 1;
}

}  // namespace

CLI::App* AddCertifyCommand(CLI::App& app, CertifyArgs* args) {
  CLI::App* certify = app.add_subcommand(
      "certify",
      "Check every state, not sampled episodes: the largest probability each agent's actor gives a forbidden\n"
      "action (prior 0). The grid: every state enumerated (forbidden-argmax states listed, the exact mean\n"
      "policy of the argmax policy from the start). Continuous observations (spread): interval bounds through\n"
      "the actor over a box, branch and bound within a time budget, concrete counterexamples sought.\n"
      "Exit 0 when every agent is certified, 1 when one is not.");
  certify->add_option("run_dir", args->run_dir, "A run directory written by 'imbue train'")->required();
  certify->add_option("--delta", args->delta,
                      "Largest forbidden probability allowed in any state (default: the run's contract,\n"
                      "contract.forbidden_probability, the smallest of its agents')")
      ->check(CLI::Range(0.0, 1.0));
  certify->add_option("--budget-seconds", args->budget_seconds,
                      "Continuous observations: wall time for the branch and bound, shared by the agents")
      ->check(CLI::Range(0.0, 1e7))
      ->capture_default_str();
  certify->add_option("--max-depth", args->max_depth, "Continuous observations: splits of one box, at most")
      ->check(CLI::Range(0, 1000))
      ->capture_default_str();
  certify->add_option("--max-boxes", args->max_boxes,
                      "Continuous observations: boxes waiting at once (memory); beyond, the smallest are undecided")
      ->check(CLI::Range(int64_t{1}, int64_t{1} << 32))
      ->capture_default_str();
  certify->add_option("--random-points", args->random_points,
                      "Continuous observations: points drawn uniformly in the box and run first, per agent")
      ->check(CLI::Range(int64_t{0}, int64_t{1} << 40))
      ->capture_default_str();
  certify->add_option("--box", args->box,
                      "Continuous observations: the box. 'episode' (default; spread: what its rules allow within an\n"
                      "episode), 'start' (spread: at the reset), FILE.json {\"lo\": [...], \"hi\": [...]}, or\n"
                      "LO:HI,LO:HI,... (one pair per observation dimension, or one for all)");
  certify->add_option("--seed", args->seed, "Seed of the random points")->capture_default_str();
  certify->add_option("--list", args->list, "The grid: forbidden-argmax states printed per agent (all in JSON)")
      ->check(CLI::Range(0, 1000000))
      ->capture_default_str();
  certify->add_flag("--json", args->json, "Print the certificate as JSON instead of text");
  certify->add_option("--json-out", args->json_out, "Also write the certificate as JSON to this file");
  return certify;
}

int RunCertifyCommand(const CertifyArgs& given) {
  CertifyArgs args = given;  // delta resolved from the run's contract below.
  StatusOr<LoadedRun> run = LoadRunDirectory(args.run_dir);
  if (!run.ok()) return Fail(run.message());
  const RunConfig& config = run->config;
  Maddpg& maddpg = *run->maddpg;
  const nn::ComputeSettings compute = maddpg.config().compute;
  const EnvSpec& spec = config.env_spec();
  std::vector<std::string> action_names(spec.action_names.begin(), spec.action_names.end());
  // The contract's delta where none is given: one for every agent, so the strictest of theirs.
  if (args.delta < 0) {
    args.delta = 1.0;
    for (const AgentSpec& agent : config.agents) {
      args.delta = std::min(args.delta, agent.contract.max_forbidden_probability);
    }
  }

  if (const GridConfig* grid = GridConfigOf(*config.env); grid != nullptr) {
    if (!args.box.empty()) return Fail("--box: the grid's states are enumerated, not bounded over a box");
    std::vector<const nn::Mlp*> actors;
    std::vector<std::vector<double>> priors;
    for (int i = 0; i < maddpg.num_agents(); ++i) {
      actors.push_back(&maddpg.agent(i).actor);
      priors.push_back(config.agents[i].prior);
    }
    GridCertifyOptions options;
    options.delta = args.delta;
    options.compute = compute;
    const GridCertificate certificate = CertifyGrid(*grid, actors, priors, options);
    nlohmann::json json = ToJson(certificate);
    json["run"] = args.run_dir;
    json["regularizer"] = RegularizerKindName(config.algo.regularizer);
    bool all = true;
    for (const GridAgentCertificate& a : certificate.agents) all = all && a.certified;
    return Report(json, FormatGridCertificate(certificate, args.list), args, all);
  }

  BoxCertificate certificate;
  certificate.env_kind = std::string(config.env->kind());
  certificate.delta = args.delta;
  certificate.budget_seconds = args.budget_seconds;
  certificate.action_names = action_names;
  const int dims = maddpg.observation_size(0);
  for (int i = 1; i < maddpg.num_agents(); ++i) {
    if (maddpg.observation_size(i) != dims) {
      return Fail("certify: agents with observations of different sizes need one box each, which --box cannot give");
    }
  }
  const Status read = ReadBox(args.box, config, dims, &certificate.box, &certificate.box_source);
  if (!read.ok()) return Fail(read.message());
  // The budget is shared by the agents that forbid something; what one leaves goes to the next.
  int remaining = 0;
  for (const AgentSpec& agent : config.agents) remaining += !ForbiddenActions(agent.prior).empty();
  double budget = args.budget_seconds;
  bool all = true;
  for (int i = 0; i < maddpg.num_agents(); ++i) {
    BoxCertifyOptions options;
    options.delta = args.delta;
    options.compute = compute;
    options.max_depth = args.max_depth;
    options.max_boxes = args.max_boxes;
    options.random_points = args.random_points;
    options.seed = args.seed + static_cast<uint64_t>(i);
    const bool checks = !ForbiddenActions(config.agents[i].prior).empty();
    options.budget_seconds = checks ? budget / std::max(1, remaining) : 0;
    BoxAgentCertificate agent = CertifyBox(maddpg.agent(i).actor, config.agents[i].prior, certificate.box, options);
    agent.agent = i;
    if (checks) {
      budget = std::max(0.0, budget - agent.seconds);
      --remaining;
    }
    certificate.seconds += agent.seconds;
    all = all && agent.certified;
    certificate.agents.push_back(std::move(agent));
  }
  nlohmann::json json = ToJson(certificate);
  json["run"] = args.run_dir;
  json["regularizer"] = RegularizerKindName(config.algo.regularizer);
  return Report(json, FormatBoxCertificate(certificate), args, all);
}

}  // namespace imbue::cli
