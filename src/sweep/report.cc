#include "imbue/sweep/report.h"

#include <sys/stat.h>

#include <cerrno>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <limits>
#include <map>
#include <regex>
#include <set>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "imbue/env/env.h"
#include "imbue/io/files.h"
#include "imbue/sweep/sweep.h"

namespace imbue {
namespace {

namespace fs = std::filesystem;

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr double kInf = std::numeric_limits<double>::infinity();
// The largest of each file a sweep writes is far below these: sweep.json of
// kMaxSweepPoints points is about 30 MB, an evaluation of 1024 agents a few.
constexpr uintmax_t kMaxManifestBytes = 128 << 20;
constexpr uintmax_t kMaxEvaluationBytes = 64 << 20;
constexpr uintmax_t kMaxRecordBytes = 1 << 20;
constexpr size_t kMaxAgents = 1024;  // As a config has at most.
constexpr size_t kMaxNameBytes = 255;  // A path component (NAME_MAX).

// A file of the sweep directory: a regular file, not a symbolic link (which
// could lead anywhere), of at most max_bytes. The error names the file.
StatusOr<std::string> ReadSweepFile(const fs::path& path, uintmax_t max_bytes) {
  struct stat info {};
  if (::lstat(path.c_str(), &info) != 0) {
    return Status::Error(fmt::format("{}: cannot read: {}", path.string(), std::strerror(errno)));
  }
  if (S_ISLNK(info.st_mode)) {
    return Status::Error(fmt::format("{}: is a symbolic link; a report reads only the sweep directory's own files",
                                     path.string()));
  }
  if (!S_ISREG(info.st_mode)) return Status::Error(fmt::format("{}: is not a regular file", path.string()));
  if (static_cast<uintmax_t>(info.st_size) > max_bytes) {
    return Status::Error(fmt::format("{}: {} bytes, more than 'imbue sweep' writes ({} at most)", path.string(),
                                     info.st_size, max_bytes));
  }
  return ReadFile(path.string());
}

StatusOr<nlohmann::json> ParseJson(std::string_view text, const std::string& where) {
  nlohmann::json parsed = nlohmann::json::parse(text, nullptr, /*allow_exceptions=*/false);
  if (parsed.is_discarded()) return Status::Error(fmt::format("{}: not valid JSON", where));
  if (!parsed.is_object()) return Status::Error(fmt::format("{}: expected a JSON object", where));
  return parsed;
}

// A name as a message quotes it: JSON-escaped, so that control bytes show.
std::string Quoted(const std::string& text) {
  return nlohmann::json(text).dump(-1, ' ', false, nlohmann::json::error_handler_t::replace);
}

// Where a point's name stays inside the sweep directory: one path component.
std::string NameProblem(const std::string& name) {
  if (name.empty()) return "is empty";
  if (name == "." || name == "..") return "is not a directory of its own";
  if (name.find('/') != std::string::npos) return "holds a '/' (it would lead outside the sweep directory)";
  if (name.find('\0') != std::string::npos) return "holds a NUL byte";
  // A longer name is the sweep's too (its point failed, as it could not be
  // made): listed as not finished, not refused.
  return "";
}

// A per-agent measure: a number, or null (nlohmann writes NaN and infinity so),
// read as null_means; absent is NaN.
StatusOr<double> AgentNumber(const nlohmann::json& agent, const char* key, double null_means, const std::string& where,
                             size_t index) {
  const auto it = agent.find(key);
  if (it == agent.end()) return kNaN;
  if (it->is_null()) return null_means;
  if (!it->is_number()) {
    return Status::Error(fmt::format("{}: agents[{}].{}: expected a number, got {}", where, index, key, it->type_name()));
  }
  const double value = it->get<double>();
  if (!std::isfinite(value)) return Status::Error(fmt::format("{}: agents[{}].{}: not a finite number", where, index, key));
  return value;
}

// A swept value for a table: TOML text, but a string without its quotes.
std::string DisplayValue(const std::string& toml_text) {
  if (toml_text.size() >= 2 && toml_text.front() == '"' && toml_text.back() == '"') {
    return toml_text.substr(1, toml_text.size() - 2);
  }
  return toml_text;
}

std::string Cell(double value, int digits = 4) {
  if (std::isnan(value)) return "";
  if (std::isinf(value)) return value > 0 ? "inf" : "-inf";
  return fmt::format("{:.{}g}", value, digits);
}

bool PlainNumber(const std::string& text) {
  static const std::regex kNumber(R"([+-]?(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][+-]?[0-9]+)?|[+-]?inf|nan)");
  return text.size() <= 64 && std::regex_match(text, kNumber);
}

std::string MarkdownTable(const std::vector<std::string>& header, const std::vector<std::vector<std::string>>& rows) {
  std::string out = "|";
  for (const std::string& h : header) out += " " + MarkdownCell(h) + " |";
  out += "\n|";
  for (size_t i = 0; i < header.size(); ++i) out += "---|";
  out += "\n";
  for (const auto& row : rows) {
    out += "|";
    for (const std::string& cell : row) out += " " + MarkdownCell(cell) + " |";
    out += "\n";
  }
  return out;
}

std::string Csv(const std::vector<std::string>& header, const std::vector<std::vector<std::string>>& rows) {
  std::string out;
  for (size_t i = 0; i < header.size(); ++i) out += (i ? "," : "") + CsvCell(header[i]);
  out += "\n";
  for (const auto& row : rows) {
    for (size_t i = 0; i < row.size(); ++i) out += (i ? "," : "") + CsvCell(row[i]);
    out += "\n";
  }
  return out;
}

}  // namespace

const std::vector<std::string>& ReportMeasureNames() {
  static const std::vector<std::string> names = {"mean_return",  "success_rate", "forbidden_actions",
                                                 "policy_tv",    "policy_kl",    "frequency_tv",
                                                 "optimal_fraction", "seconds"};
  return names;
}

std::vector<double> MeasureValues(const ReportMeasures& m) {
  return {m.mean_return, m.success_rate, m.forbidden_actions, m.policy_tv,
          m.policy_kl,   m.frequency_tv, m.optimal_fraction,  m.seconds};
}

double StudentT975(int degrees) {
  static const double kTable[] = {12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228,
                                  2.201,  2.179, 2.160, 2.145, 2.131, 2.120, 2.110, 2.101, 2.093, 2.086,
                                  2.080,  2.074, 2.069, 2.064, 2.060, 2.056, 2.052, 2.048, 2.045, 2.042};
  if (degrees < 1) return kNaN;
  if (degrees <= 30) return kTable[degrees - 1];
  if (degrees <= 60) return 2.000;
  if (degrees <= 120) return 1.980;
  return 1.960;
}

std::string CsvCell(const std::string& text) {
  std::string cell = text;
  // A spreadsheet runs a cell beginning with one of these as a formula (a tab
  // or carriage return first is skipped by some, then the rest is run).
  if (!cell.empty() && std::string_view("=+-@\t\r").find(cell.front()) != std::string_view::npos &&
      !PlainNumber(cell)) {
    cell = "'" + cell;
  }
  if (cell.find_first_of(",\"\n\r") == std::string::npos) return cell;
  std::string quoted = "\"";
  for (const char c : cell) quoted += c == '"' ? std::string("\"\"") : std::string(1, c);
  return quoted + "\"";
}

std::string MarkdownCell(const std::string& text) {
  std::string out;
  for (const char c : text) {
    switch (c) {
      case '|': out += "\\|"; break;
      case '\\': out += "\\\\"; break;
      case '`': out += "\\`"; break;
      case '[': out += "\\["; break;
      case ']': out += "\\]"; break;
      case '<': out += "&lt;"; break;
      case '>': out += "&gt;"; break;
      case '&': out += "&amp;"; break;
      case '\n': case '\r': case '\t': out += ' '; break;
      default: out += c;
    }
  }
  return out;
}

StatusOr<SweepManifest> ParseSweepManifest(std::string_view text, const std::string& where) {
  const StatusOr<nlohmann::json> parsed = ParseJson(text, where);
  if (!parsed.ok()) return parsed.status();
  const nlohmann::json& root = *parsed;
  SweepManifest manifest;
  const auto axes = root.find("axes");
  if (axes == root.end() || !axes->is_array()) return Status::Error(fmt::format("{}: no list of axes", where));
  std::set<std::string> keys;
  for (size_t a = 0; a < axes->size(); ++a) {
    const nlohmann::json& axis = (*axes)[a];
    const auto axis_keys = axis.is_object() ? axis.find("keys") : axis.end();
    if (!axis.is_object() || axis_keys == axis.end() || !axis_keys->is_array()) {
      return Status::Error(fmt::format("{}: axes[{}]: expected an object with a list of keys", where, a));
    }
    for (const nlohmann::json& key : *axis_keys) {
      if (!key.is_string() || key.get<std::string>().empty()) {
        return Status::Error(fmt::format("{}: axes[{}]: a key that is not a non-empty string", where, a));
      }
      if (!keys.insert(key.get<std::string>()).second) {
        return Status::Error(fmt::format("{}: axes[{}]: the key {} twice", where, a, Quoted(key.get<std::string>())));
      }
      if (keys.size() > static_cast<size_t>(kMaxSweptKeys)) {
        return Status::Error(fmt::format("{}: more than the {} swept keys a sweep may have", where, kMaxSweptKeys));
      }
      manifest.keys.push_back(key.get<std::string>());
    }
  }
  const auto points = root.find("points");
  if (points == root.end() || !points->is_array()) return Status::Error(fmt::format("{}: no list of points", where));
  if (points->size() > static_cast<size_t>(kMaxSweepPoints)) {
    return Status::Error(fmt::format("{}: {} points, more than the {} a sweep may have", where, points->size(),
                                     kMaxSweepPoints));
  }
  std::set<std::string> names;
  std::set<int> indices;
  for (size_t p = 0; p < points->size(); ++p) {
    const nlohmann::json& entry = (*points)[p];
    if (!entry.is_object()) return Status::Error(fmt::format("{}: points[{}]: expected an object", where, p));
    ManifestPoint point;
    const auto index = entry.find("index");
    if (index == entry.end() || !index->is_number_integer() || index->get<int64_t>() < 0 ||
        index->get<int64_t>() >= kMaxSweepPoints) {
      return Status::Error(fmt::format("{}: points[{}]: index: expected an integer in [0, {})", where, p,
                                       kMaxSweepPoints));
    }
    point.index = static_cast<int>(index->get<int64_t>());
    if (!indices.insert(point.index).second) {
      return Status::Error(fmt::format("{}: points[{}]: index {} twice", where, p, point.index));
    }
    const auto name = entry.find("name");
    if (name == entry.end() || !name->is_string()) {
      return Status::Error(fmt::format("{}: points[{}]: name: expected a string", where, p));
    }
    point.name = name->get<std::string>();
    const std::string problem = NameProblem(point.name);
    if (!problem.empty()) {
      return Status::Error(fmt::format("{}: points[{}]: the name {} {}: not a point's directory of this sweep",
                                       where, p, Quoted(point.name), problem));
    }
    if (!names.insert(point.name).second) {
      return Status::Error(fmt::format("{}: points[{}]: the name {} twice", where, p, Quoted(point.name)));
    }
    const auto values = entry.find("values");
    if (values == entry.end() || !values->is_object()) {
      return Status::Error(fmt::format("{}: points[{}] ({}): values: expected an object", where, p, Quoted(point.name)));
    }
    for (const std::string& key : manifest.keys) {
      const auto value = values->find(key);
      if (value == values->end() || !value->is_string()) {
        return Status::Error(fmt::format("{}: points[{}] ({}): no value of {}", where, p, Quoted(point.name),
                                         Quoted(key)));
      }
      point.values.push_back(value->get<std::string>());
    }
    const auto digest = entry.find("config_digest");
    if (digest != entry.end()) {
      if (!digest->is_string()) {
        return Status::Error(fmt::format("{}: points[{}] ({}): config_digest: expected a string", where, p,
                                         Quoted(point.name)));
      }
      point.config_digest = digest->get<std::string>();
    }
    manifest.points.push_back(std::move(point));
  }
  return manifest;
}

StatusOr<ReportMeasures> ParseEvaluation(std::string_view text, const std::string& where) {
  const StatusOr<nlohmann::json> parsed = ParseJson(text, where);
  if (!parsed.ok()) return parsed.status();
  const nlohmann::json& e = *parsed;
  const auto mean_return = e.find("mean_return");
  if (mean_return == e.end() || !mean_return->is_number() || !std::isfinite(mean_return->get<double>())) {
    return Status::Error(fmt::format("{}: mean_return: expected a finite number", where));
  }
  const auto agents = e.find("agents");
  if (agents == e.end() || !agents->is_array()) return Status::Error(fmt::format("{}: no list of agents", where));
  if (agents->empty()) return Status::Error(fmt::format("{}: 'agents' is empty: an evaluation has one entry per agent", where));
  if (agents->size() > kMaxAgents) {
    return Status::Error(fmt::format("{}: {} agents, more than a config may have ({})", where, agents->size(), kMaxAgents));
  }
  ReportMeasures m;
  m.mean_return = mean_return->get<double>();
  m.forbidden_actions = 0;
  bool any_success = false;
  // Each measure: the mean over the agents that have it.
  struct Mean {
    const char* key;
    double null_means;
    double sum = 0;
    int count = 0;
  };
  Mean means[] = {{"success_rate", kNaN}, {"mean_policy_tv", kNaN}, {"mean_policy_kl", kInf},
                  {"frequency_tv", kNaN}, {kOptimalFractionKey, kNaN}};
  for (size_t i = 0; i < agents->size(); ++i) {
    const nlohmann::json& agent = (*agents)[i];
    if (!agent.is_object()) return Status::Error(fmt::format("{}: agents[{}]: expected an object", where, i));
    const auto forbidden = agent.find("forbidden_actions");
    if (forbidden != agent.end()) {
      if (!forbidden->is_number() || !(forbidden->get<double>() >= 0) || !std::isfinite(forbidden->get<double>())) {
        return Status::Error(fmt::format("{}: agents[{}].forbidden_actions: expected a count", where, i));
      }
      m.forbidden_actions += forbidden->get<double>();
    }
    any_success = any_success || agent.contains("success_rate");
    for (Mean& mean : means) {
      const StatusOr<double> value = AgentNumber(agent, mean.key, mean.null_means, where, i);
      if (!value.ok()) return value.status();
      if (!agent.contains(mean.key)) continue;
      mean.sum += *value;
      ++mean.count;
    }
  }
  auto mean_of = [&](int k) { return means[k].count > 0 ? means[k].sum / means[k].count : kNaN; };
  m.success_rate = any_success ? mean_of(0) : kNaN;
  m.policy_tv = mean_of(1);
  m.policy_kl = mean_of(2);
  m.frequency_tv = mean_of(3);
  m.optimal_fraction = mean_of(4);
  m.seconds = kNaN;
  return m;
}

StatusOr<PointRecord> ParsePointRecord(std::string_view text, const std::string& where) {
  const StatusOr<nlohmann::json> parsed = ParseJson(text, where);
  if (!parsed.ok()) return parsed.status();
  const nlohmann::json& r = *parsed;
  PointRecord record;
  auto string_field = [&](const char* key, std::string* out) -> Status {
    const auto it = r.find(key);
    if (it == r.end()) return OkStatus();
    if (!it->is_string()) return Status::Error(fmt::format("{}: {}: expected a string", where, key));
    *out = it->get<std::string>();
    return OkStatus();
  };
  IMBUE_RETURN_IF_ERROR(string_field("status", &record.status));
  IMBUE_RETURN_IF_ERROR(string_field("error", &record.error));
  IMBUE_RETURN_IF_ERROR(string_field("config_digest", &record.config_digest));
  record.seconds = kNaN;
  const auto seconds = r.find("seconds");
  if (seconds != r.end()) {
    if (!seconds->is_number() || !(seconds->get<double>() >= 0) || !std::isfinite(seconds->get<double>())) {
      return Status::Error(fmt::format("{}: seconds: expected a number of seconds", where));
    }
    record.seconds = seconds->get<double>();
  }
  return record;
}

StatusOr<SweepReport> BuildSweepReport(const std::string& sweep_dir) {
  const fs::path dir(sweep_dir);
  std::error_code ec;
  if (!fs::is_directory(dir, ec)) return Status::Error(fmt::format("{}: not a directory", sweep_dir));
  const fs::path manifest_path = dir / "sweep.json";
  const StatusOr<std::string> manifest_text = ReadSweepFile(manifest_path, kMaxManifestBytes);
  if (!manifest_text.ok()) {
    return Status::Error(fmt::format("{}: no readable sweep.json: not a directory written by 'imbue sweep' ({})",
                                     sweep_dir, manifest_text.message()));
  }
  const StatusOr<SweepManifest> manifest = ParseSweepManifest(*manifest_text, manifest_path.string());
  if (!manifest.ok()) return manifest.status();
  SweepReport report;
  report.keys = manifest->keys;
  for (const std::string& key : report.keys) {
    if (key != "seed") report.setting_keys.push_back(key);
  }
  for (const ManifestPoint& point : manifest->points) {
    ReportRun run;
    run.index = point.index;
    run.name = point.name;
    for (const std::string& value : point.values) run.values.push_back(DisplayValue(value));
    const fs::path point_dir = dir / point.name;
    struct stat info {};
    if (::lstat(point_dir.c_str(), &info) != 0) {
      const int error = errno;
      report.unfinished.push_back(
          error == ENOENT ? fmt::format("{}: not started", run.name)
          : run.name.size() > kMaxNameBytes
              ? fmt::format("{}: its directory name is {} bytes, more than a file name may have", run.name,
                            run.name.size())
              : fmt::format("{}: {}", run.name, std::strerror(error)));
      continue;
    }
    if (S_ISLNK(info.st_mode)) {
      return Status::Error(fmt::format("{}: is a symbolic link; a report reads only the sweep directory's own points",
                                       point_dir.string()));
    }
    if (!S_ISDIR(info.st_mode)) {
      report.unfinished.push_back(fmt::format("{}: not a directory", run.name));
      continue;
    }
    const fs::path record_path = point_dir / "point.json";
    if (::lstat(record_path.c_str(), &info) != 0) {
      report.unfinished.push_back(fmt::format("{}: not finished", run.name));
      continue;
    }
    const StatusOr<std::string> record_text = ReadSweepFile(record_path, kMaxRecordBytes);
    if (!record_text.ok()) return record_text.status();
    const StatusOr<PointRecord> record = ParsePointRecord(*record_text, record_path.string());
    if (!record.ok()) return record.status();
    if (record->status != "done") {
      report.unfinished.push_back(fmt::format(
          "{}: {}", run.name, record->status == "failed" ? "failed: " + record->error : "not finished"));
      continue;
    }
    if (!point.config_digest.empty() && !record->config_digest.empty() &&
        point.config_digest != record->config_digest) {
      return Status::Error(fmt::format(
          "{}: a run of other settings than sweep.json's (digest {}, sweep.json's {}): its results are not this "
          "sweep's; start the sweep again to find the setting that differs",
          record_path.string(), record->config_digest, point.config_digest));
    }
    const fs::path evaluation_path = point_dir / "evaluation.json";
    const StatusOr<std::string> evaluation_text = ReadSweepFile(evaluation_path, kMaxEvaluationBytes);
    StatusOr<ReportMeasures> measures = evaluation_text.ok()
                                            ? ParseEvaluation(*evaluation_text, evaluation_path.string())
                                            : StatusOr<ReportMeasures>(evaluation_text.status());
    if (!measures.ok()) {
      return Status::Error(fmt::format("{} (the point is marked done: remove its point.json and start the sweep "
                                       "again to evaluate it anew)",
                                       measures.message()));
    }
    run.measures = *measures;
    run.measures.seconds = record->seconds;
    report.runs.push_back(std::move(run));
  }
  SummarizeSettings(report);
  return report;
}

void SummarizeSettings(SweepReport& report) {
  std::map<std::vector<std::string>, std::vector<const ReportRun*>> groups;
  std::vector<std::vector<std::string>> group_order;
  for (const ReportRun& run : report.runs) {
    std::vector<std::string> setting;
    for (size_t k = 0; k < report.keys.size() && k < run.values.size(); ++k) {
      if (report.keys[k] != "seed") setting.push_back(run.values[k]);
    }
    if (!groups.count(setting)) group_order.push_back(setting);
    groups[setting].push_back(&run);
  }
  const size_t measures = ReportMeasureNames().size();
  report.settings.clear();
  for (const std::vector<std::string>& setting : group_order) {
    const std::vector<const ReportRun*>& members = groups[setting];
    ReportSetting s;
    s.values = setting;
    s.runs = static_cast<int>(members.size());
    s.mean.assign(measures, 0.0);
    s.ci95.assign(measures, kNaN);
    for (size_t m = 0; m < measures; ++m) {
      double sum = 0;
      for (const ReportRun* run : members) sum += MeasureValues(run->measures)[m];
      const double mean = sum / members.size();
      s.mean[m] = mean;
      if (members.size() > 1 && std::isfinite(mean)) {
        double squares = 0;
        for (const ReportRun* run : members) squares += std::pow(MeasureValues(run->measures)[m] - mean, 2);
        const double sd = std::sqrt(squares / (members.size() - 1));
        s.ci95[m] = StudentT975(static_cast<int>(members.size()) - 1) * sd / std::sqrt(members.size());
      }
    }
    report.settings.push_back(std::move(s));
  }
}

ReportTables RenderSweepReport(const SweepReport& report) {
  const std::vector<std::string>& names = ReportMeasureNames();
  ReportTables tables;
  std::vector<std::string> header = {"index", "name"};
  header.insert(header.end(), report.keys.begin(), report.keys.end());
  header.insert(header.end(), names.begin(), names.end());
  std::vector<std::vector<std::string>> rows;
  for (const ReportRun& run : report.runs) {
    std::vector<std::string> row = {std::to_string(run.index), run.name};
    row.insert(row.end(), run.values.begin(), run.values.end());
    for (const double v : MeasureValues(run.measures)) row.push_back(Cell(v, 6));
    rows.push_back(std::move(row));
  }
  tables.runs_csv = Csv(header, rows);
  tables.runs_md = MarkdownTable(header, rows);

  std::vector<std::string> setting_header = report.setting_keys;
  setting_header.push_back("runs");
  std::vector<std::string> md_header = setting_header;
  for (const std::string& name : names) {
    setting_header.push_back(name);
    setting_header.push_back(name + "_ci95");
    md_header.push_back(name + " (95% CI)");
  }
  std::vector<std::vector<std::string>> csv_rows, md_rows;
  for (const ReportSetting& s : report.settings) {
    std::vector<std::string> csv_row = s.values, md_row = s.values;
    csv_row.push_back(std::to_string(s.runs));
    md_row.push_back(std::to_string(s.runs));
    for (size_t m = 0; m < names.size() && m < s.mean.size() && m < s.ci95.size(); ++m) {
      csv_row.push_back(Cell(s.mean[m], 6));
      csv_row.push_back(Cell(s.ci95[m], 6));
      md_row.push_back(std::isnan(s.ci95[m]) ? Cell(s.mean[m]) : Cell(s.mean[m]) + " ± " + Cell(s.ci95[m], 2));
    }
    csv_rows.push_back(std::move(csv_row));
    md_rows.push_back(std::move(md_row));
  }
  tables.settings_csv = Csv(setting_header, csv_rows);
  tables.settings_md = MarkdownTable(md_header, md_rows);
  if (!report.unfinished.empty()) {
    tables.settings_md += "\nNot in the tables:\n\n";
    for (const std::string& u : report.unfinished) tables.settings_md += "- " + MarkdownCell(u) + "\n";
  }
  return tables;
}

Status WriteSweepReport(const SweepReport& report, const std::string& out_dir) {
  std::error_code ec;
  fs::create_directories(out_dir, ec);
  if (ec) return Status::Error(fmt::format("{}: cannot create: {}", out_dir, ec.message()));
  const ReportTables tables = RenderSweepReport(report);
  IMBUE_RETURN_IF_ERROR(WriteFileAtomically((fs::path(out_dir) / "runs.csv").string(), tables.runs_csv));
  IMBUE_RETURN_IF_ERROR(WriteFileAtomically((fs::path(out_dir) / "runs.md").string(), tables.runs_md));
  IMBUE_RETURN_IF_ERROR(WriteFileAtomically((fs::path(out_dir) / "settings.csv").string(), tables.settings_csv));
  return WriteFileAtomically((fs::path(out_dir) / "settings.md").string(), tables.settings_md);
}

}  // namespace imbue
