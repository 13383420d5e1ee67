// libFuzzer target for what `imbue report` reads: the same bytes as a
// sweep.json, a point's evaluation.json and its point.json. Each must be
// read or refused with an error naming its file, never crash; a sweep.json
// that is read gives tables whose every row has the header's cells, whose
// CSV cells a spreadsheet would not run as formulas, and whose Markdown
// rows have exactly one unescaped '|' per column boundary.

#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <string_view>
#include <vector>

#include "imbue/sweep/report.h"

namespace {

[[noreturn]] void Fail(const char* what, const std::string& detail = "") {
  std::fprintf(stderr, "report_inputs_fuzzer: %s %s\n", what, detail.c_str());
  std::abort();
}

template <class T>
void ExpectNamed(const imbue::StatusOr<T>& result, const char* where) {
  if (!result.ok() && result.message().rfind(where, 0) != 0) Fail("an error that does not name its file:", result.message());
}

// The rows of a CSV text (RFC 4180: quoted fields may hold commas, quotes
// doubled, line breaks).
std::vector<std::vector<std::string>> ParseCsv(const std::string& text) {
  std::vector<std::vector<std::string>> rows(1, std::vector<std::string>(1));
  bool quoted = false;
  for (size_t i = 0; i < text.size(); ++i) {
    const char c = text[i];
    std::string& cell = rows.back().back();
    if (quoted) {
      if (c == '"' && i + 1 < text.size() && text[i + 1] == '"') {
        cell += '"';
        ++i;
      } else if (c == '"') {
        quoted = false;
      } else {
        cell += c;
      }
    } else if (c == '"') {
      quoted = true;
    } else if (c == ',') {
      rows.back().emplace_back();
    } else if (c == '\n') {
      rows.emplace_back(1);
    } else {
      cell += c;
    }
  }
  if (quoted) Fail("a CSV field left open");
  if (rows.back().size() == 1 && rows.back()[0].empty()) rows.pop_back();
  return rows;
}

void CheckCsv(const std::string& text) {
  const std::vector<std::vector<std::string>> rows = ParseCsv(text);
  if (rows.empty()) Fail("a CSV without its header");
  for (const auto& row : rows) {
    if (row.size() != rows[0].size()) Fail("a CSV row of another width");
    for (const std::string& cell : row) {
      if (!cell.empty() && std::string_view("=+-@\t\r").find(cell[0]) != std::string_view::npos &&
          imbue::CsvCell(cell) != cell) {
        Fail("a CSV cell a spreadsheet would run:", cell);
      }
    }
  }
}

void CheckMarkdown(const std::string& text, size_t columns) {
  size_t start = 0;
  while (start < text.size()) {
    const size_t end = text.find('\n', start);
    const std::string line = text.substr(start, end - start);
    start = end == std::string::npos ? text.size() : end + 1;
    if (line.empty() || line[0] != '|') break;  // The table ends; the unfinished list follows.
    size_t pipes = 0;
    for (size_t i = 0; i < line.size(); ++i) {
      if (line[i] == '\\') {
        ++i;
      } else if (line[i] == '|') {
        ++pipes;
      }
    }
    if (pipes != columns + 1) Fail("a Markdown row of another width:", line);
    if (line.find('<') != std::string::npos) Fail("HTML in a Markdown table:", line);
  }
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  const imbue::StatusOr<imbue::ReportMeasures> measures = imbue::ParseEvaluation(text, "P/evaluation.json");
  ExpectNamed(measures, "P/evaluation.json");
  const imbue::StatusOr<imbue::PointRecord> record = imbue::ParsePointRecord(text, "P/point.json");
  ExpectNamed(record, "P/point.json");
  const imbue::StatusOr<imbue::SweepManifest> manifest = imbue::ParseSweepManifest(text, "S/sweep.json");
  ExpectNamed(manifest, "S/sweep.json");
  if (!manifest.ok()) return 0;
  // Every point as a finished run of these measures (the first 64: the
  // tables' shape does not change with more).
  imbue::SweepReport report;
  report.keys = manifest->keys;
  for (const std::string& key : report.keys) {
    if (key != "seed") report.setting_keys.push_back(key);
  }
  for (const imbue::ManifestPoint& point : manifest->points) {
    if (report.runs.size() == 64) break;
    if (point.values.size() != report.keys.size()) Fail("a point without a value per key");
    imbue::ReportRun run;
    run.index = point.index;
    run.name = point.name;
    run.values = point.values;
    if (measures.ok()) run.measures = *measures;
    report.runs.push_back(run);
    report.unfinished.push_back(point.name + ": " + point.config_digest);
  }
  imbue::SummarizeSettings(report);
  const imbue::ReportTables tables = imbue::RenderSweepReport(report);
  CheckCsv(tables.runs_csv);
  CheckCsv(tables.settings_csv);
  CheckMarkdown(tables.runs_md, 2 + report.keys.size() + imbue::ReportMeasureNames().size());
  CheckMarkdown(tables.settings_md, report.setting_keys.size() + 1 + imbue::ReportMeasureNames().size());
  return 0;
}
