#include "imbue/sweep/report.h"

#include <cmath>
#include <filesystem>
#include <limits>
#include <map>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "imbue/io/files.h"

namespace imbue {
namespace {

namespace fs = std::filesystem;

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

StatusOr<nlohmann::json> ReadJson(const fs::path& path) {
  const StatusOr<std::string> text = ReadFile(path.string());
  if (!text.ok()) return text.status();
  nlohmann::json parsed = nlohmann::json::parse(*text, nullptr, /*allow_exceptions=*/false);
  if (parsed.is_discarded()) return Status::Error(fmt::format("{}: not valid JSON", path.string()));
  return parsed;
}

// The mean over agents of a per-agent number; NaN where no agent has it.
double AgentMean(const nlohmann::json& agents, const char* key) {
  double sum = 0;
  int count = 0;
  for (const nlohmann::json& agent : agents) {
    const auto it = agent.find(key);
    if (it == agent.end()) continue;
    // inf (a forbidden action the policy takes) is written as null.
    sum += it->is_number() ? it->get<double>() : std::numeric_limits<double>::infinity();
    ++count;
  }
  return count > 0 ? sum / count : kNaN;
}

StatusOr<ReportMeasures> ReadMeasures(const fs::path& dir) {
  const StatusOr<nlohmann::json> evaluation = ReadJson(dir / "evaluation.json");
  if (!evaluation.ok()) return evaluation.status();
  const StatusOr<nlohmann::json> point = ReadJson(dir / "point.json");
  if (!point.ok()) return point.status();
  const nlohmann::json& e = *evaluation;
  if (!e.contains("agents") || !e["agents"].is_array() || !e.contains("mean_return")) {
    return Status::Error(fmt::format("{}: no agents or mean_return", (dir / "evaluation.json").string()));
  }
  ReportMeasures m;
  m.mean_return = e["mean_return"].get<double>();
  m.success_rate = e.value("defines_success", false) || e["agents"][0].contains("success_rate")
                       ? AgentMean(e["agents"], "success_rate")
                       : kNaN;
  m.forbidden_actions = 0;
  for (const nlohmann::json& agent : e["agents"]) m.forbidden_actions += agent.value("forbidden_actions", 0.0);
  m.policy_tv = AgentMean(e["agents"], "mean_policy_tv");
  m.policy_kl = AgentMean(e["agents"], "mean_policy_kl");
  m.frequency_tv = AgentMean(e["agents"], "frequency_tv");
  m.optimal_fraction = AgentMean(e["agents"], "optimal_fraction");
  m.seconds = point->value("seconds", kNaN);
  return m;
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

std::string CsvField(const std::string& text) {
  if (text.find_first_of(",\"\n") == std::string::npos) return text;
  std::string quoted = "\"";
  for (const char c : text) quoted += c == '"' ? std::string("\"\"") : std::string(1, c);
  return quoted + "\"";
}

std::string MarkdownTable(const std::vector<std::string>& header, const std::vector<std::vector<std::string>>& rows) {
  std::string out = "|";
  for (const std::string& h : header) out += " " + h + " |";
  out += "\n|";
  for (size_t i = 0; i < header.size(); ++i) out += "---|";
  out += "\n";
  for (const auto& row : rows) {
    out += "|";
    for (const std::string& cell : row) out += " " + cell + " |";
    out += "\n";
  }
  return out;
}

std::string Csv(const std::vector<std::string>& header, const std::vector<std::vector<std::string>>& rows) {
  std::string out;
  for (size_t i = 0; i < header.size(); ++i) out += (i ? "," : "") + CsvField(header[i]);
  out += "\n";
  for (const auto& row : rows) {
    for (size_t i = 0; i < row.size(); ++i) out += (i ? "," : "") + CsvField(row[i]);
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

StatusOr<SweepReport> BuildSweepReport(const std::string& sweep_dir) {
  const fs::path dir(sweep_dir);
  if (!fs::is_directory(dir)) return Status::Error(fmt::format("{}: not a directory", sweep_dir));
  const StatusOr<nlohmann::json> manifest = ReadJson(dir / "sweep.json");
  if (!manifest.ok()) {
    return Status::Error(fmt::format("{}: no readable sweep.json: not a directory written by 'imbue sweep' ({})",
                                     sweep_dir, manifest.message()));
  }
  SweepReport report;
  try {
    for (const nlohmann::json& axis : (*manifest)["axes"]) {
      for (const nlohmann::json& key : axis["keys"]) report.keys.push_back(key.get<std::string>());
    }
    for (const std::string& key : report.keys) {
      if (key != "seed") report.setting_keys.push_back(key);
    }
    std::map<std::vector<std::string>, std::vector<const ReportRun*>> groups;
    std::vector<std::vector<std::string>> group_order;
    for (const nlohmann::json& point : (*manifest)["points"]) {
      ReportRun run;
      run.index = point["index"].get<int>();
      run.name = point["name"].get<std::string>();
      for (const std::string& key : report.keys) run.values.push_back(DisplayValue(point["values"][key].get<std::string>()));
      const fs::path point_dir = dir / run.name;
      const StatusOr<nlohmann::json> record = ReadJson(point_dir / "point.json");
      if (!record.ok() || record->value("status", "") != "done") {
        report.unfinished.push_back(
            fmt::format("{}: {}", run.name,
                        record.ok() ? "failed: " + record->value("error", std::string("?")) : "not finished"));
        continue;
      }
      const StatusOr<ReportMeasures> measures = ReadMeasures(point_dir);
      if (!measures.ok()) {
        report.unfinished.push_back(fmt::format("{}: {}", run.name, measures.message()));
        continue;
      }
      run.measures = *measures;
      report.runs.push_back(std::move(run));
    }
    for (const ReportRun& run : report.runs) {
      std::vector<std::string> setting;
      for (size_t k = 0; k < report.keys.size(); ++k) {
        if (report.keys[k] != "seed") setting.push_back(run.values[k]);
      }
      if (!groups.count(setting)) group_order.push_back(setting);
      groups[setting].push_back(&run);
    }
    const size_t measures = ReportMeasureNames().size();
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
  } catch (const nlohmann::json::exception& error) {
    return Status::Error(fmt::format("{}: sweep.json: {}", sweep_dir, error.what()));
  }
  return report;
}

Status WriteSweepReport(const SweepReport& report, const std::string& out_dir) {
  std::error_code ec;
  fs::create_directories(out_dir, ec);
  if (ec) return Status::Error(fmt::format("{}: cannot create: {}", out_dir, ec.message()));
  const std::vector<std::string>& names = ReportMeasureNames();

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
  IMBUE_RETURN_IF_ERROR(WriteFileAtomically((fs::path(out_dir) / "runs.csv").string(), Csv(header, rows)));
  IMBUE_RETURN_IF_ERROR(WriteFileAtomically((fs::path(out_dir) / "runs.md").string(), MarkdownTable(header, rows)));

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
    for (size_t m = 0; m < names.size(); ++m) {
      csv_row.push_back(Cell(s.mean[m], 6));
      csv_row.push_back(Cell(s.ci95[m], 6));
      md_row.push_back(std::isnan(s.ci95[m]) ? Cell(s.mean[m]) : Cell(s.mean[m]) + " ± " + Cell(s.ci95[m], 2));
    }
    csv_rows.push_back(std::move(csv_row));
    md_rows.push_back(std::move(md_row));
  }
  IMBUE_RETURN_IF_ERROR(
      WriteFileAtomically((fs::path(out_dir) / "settings.csv").string(), Csv(setting_header, csv_rows)));
  std::string md = MarkdownTable(md_header, md_rows);
  if (!report.unfinished.empty()) {
    md += "\nNot in the tables:\n\n";
    for (const std::string& u : report.unfinished) md += "- " + u + "\n";
  }
  return WriteFileAtomically((fs::path(out_dir) / "settings.md").string(), md);
}

}  // namespace imbue
