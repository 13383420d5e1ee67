#pragma once
// `imbue report`: a sweep directory's runs as tables. One row per run (its
// axes' values and what its evaluation measured) and one per setting (the
// runs that differ only in seed): mean and 95% confidence interval.
#include <string>
#include <vector>

#include "imbue/core/status.h"

namespace imbue {

// The measures of one run, from its evaluation.json and point.json. NaN
// where the environment does not define it (success, optimality).
struct ReportMeasures {
  double mean_return = 0;         // Per episode, summed over agents.
  double success_rate = 0;        // Mean over agents.
  double forbidden_actions = 0;   // Summed over agents and episodes.
  double policy_tv = 0;           // TV(prior, mean policy), mean over agents: the distance to the prior.
  double policy_kl = 0;           // KL(prior || mean policy), mean over agents.
  double frequency_tv = 0;        // TV(prior, executed frequencies), mean over agents.
  double optimal_fraction = 0;    // Constrained-optimal episodes, mean over agents (the grid's).
  double seconds = 0;             // Training and evaluation wall time.
};

// The measures' names, in the tables' column order.
const std::vector<std::string>& ReportMeasureNames();
std::vector<double> MeasureValues(const ReportMeasures& m);

struct ReportRun {
  int index = 0;
  std::string name;
  std::vector<std::string> values;  // One per SweepReport::keys: TOML text, strings unquoted.
  ReportMeasures measures;
};

struct ReportSetting {
  std::vector<std::string> values;  // One per SweepReport::setting_keys.
  int runs = 0;
  std::vector<double> mean;         // Per measure.
  std::vector<double> ci95;         // Half-width of the 95% interval (Student's t); NaN for one run.
};

struct SweepReport {
  std::vector<std::string> keys;          // Every swept key.
  std::vector<std::string> setting_keys;  // The same without "seed".
  std::vector<ReportRun> runs;            // Finished points.
  std::vector<ReportSetting> settings;
  std::vector<std::string> unfinished;    // Points without an evaluation: "NAME: why".
};

// Reads SWEEP_DIR/sweep.json and every finished point's files.
StatusOr<SweepReport> BuildSweepReport(const std::string& sweep_dir);
// runs.csv, runs.md, settings.csv, settings.md into out_dir.
Status WriteSweepReport(const SweepReport& report, const std::string& out_dir);

// Student's t quantile 0.975 for `degrees` degrees of freedom.
double StudentT975(int degrees);

}  // namespace imbue
