#pragma once
// `imbue report`: a sweep directory's runs as tables. One row per run (its
// axes' values and what its evaluation measured) and one per setting (the
// runs that differ only in seed): mean and 95% confidence interval.
#include <string>
#include <string_view>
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

// What sweep.json says, checked: its swept keys (at most kMaxSweptKeys, each
// once) and its points (at most kMaxSweepPoints), each with its index, a name
// that stays inside the sweep directory (one path component: not empty, "."
// or "..", no '/' or NUL; no two points one name), a value
// for every key and, from sweeps that record it, its identity digest.
struct ManifestPoint {
  int index = 0;
  std::string name;
  std::vector<std::string> values;  // One per SweepManifest::keys: TOML text.
  std::string config_digest;        // Empty where sweep.json has none.
};
struct SweepManifest {
  std::vector<std::string> keys;
  std::vector<ManifestPoint> points;
};
// Errors name `where` (the file) and the point or key.
StatusOr<SweepManifest> ParseSweepManifest(std::string_view text, const std::string& where);

// A point's evaluation.json, checked: an object with a finite mean_return and
// a non-empty list of agents (at most 1024, as a config has), each measure a
// number or null (NaN, or for policy_kl infinity), forbidden_actions a count.
// Errors name `where`. seconds is left NaN (point.json holds it).
StatusOr<ReportMeasures> ParseEvaluation(std::string_view text, const std::string& where);

// A point's point.json: its status ("done", "failed"), error, seconds and
// identity digest, each of the type the sweep writes. Errors name `where`.
struct PointRecord {
  std::string status;
  std::string error;
  double seconds = 0;          // NaN where absent.
  std::string config_digest;   // Empty where absent (a point of an earlier binary).
};
StatusOr<PointRecord> ParsePointRecord(std::string_view text, const std::string& where);

// Reads SWEEP_DIR/sweep.json and every finished point's files. A point that
// is not finished is listed in `unfinished`; a finished one whose files are
// damaged, or that holds a run of other settings than sweep.json's, is an
// error naming its file (a table without it would look complete). Nothing is
// read outside the sweep directory: a point's directory that is a symbolic
// link is refused, and so is every file that is one or is not a regular file.
StatusOr<SweepReport> BuildSweepReport(const std::string& sweep_dir);

// Fills report.settings from report.runs: the runs grouped by their values
// but seed's, mean and 95% interval per measure.
void SummarizeSettings(SweepReport& report);

// The four tables as text. Cells from the sweep's files (names, keys, values)
// are neutralized for the programs that open them: in the CSV files, a cell
// a spreadsheet would run as a formula (beginning with = + - @, a tab or a
// carriage return, and not a plain number) is prefixed with ', and a cell
// holding a comma, quote or line break is quoted; in the Markdown files,
// | \ ` [ ] < > & are escaped and line breaks become spaces.
struct ReportTables {
  std::string runs_csv, runs_md, settings_csv, settings_md;
};
ReportTables RenderSweepReport(const SweepReport& report);
std::string CsvCell(const std::string& text);
std::string MarkdownCell(const std::string& text);

// runs.csv, runs.md, settings.csv, settings.md into out_dir.
Status WriteSweepReport(const SweepReport& report, const std::string& out_dir);

// Student's t quantile 0.975 for `degrees` degrees of freedom.
double StudentT975(int degrees);

}  // namespace imbue
