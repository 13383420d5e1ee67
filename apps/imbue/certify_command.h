#pragma once
// `imbue certify RUN_DIR`: whether each agent's forbidden actions stay below
// delta in every state (imbue/analysis/certify.h, docs/certify.md).
#include <cstdint>
#include <string>

#include <CLI/CLI.hpp>

namespace imbue::cli {

struct CertifyArgs {
  std::string run_dir;
  double delta = -1;  // Negative: the run's contract (contract.forbidden_probability).
  double budget_seconds = 60;
  int max_depth = 60;
  int64_t max_boxes = 1000000;
  int64_t random_points = 100000;
  std::string box;  // Empty: the environment's own bounds.
  uint64_t seed = 1;
  int list = 20;
  bool json = false;
  std::string json_out;
};

// Adds the subcommand and its options to app; main dispatches to
// RunCertifyCommand when it is parsed.
CLI::App* AddCertifyCommand(CLI::App& app, CertifyArgs* args);

// Exit codes: 0 every agent certified, 1 some agent not (a counterexample,
// or undecided within the budget), 2 bad input.
int RunCertifyCommand(CertifyArgs args);

}  // namespace imbue::cli
