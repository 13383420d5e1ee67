#include "imbue/sweep/sweep.h"

#include <fcntl.h>
#include <sys/file.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <map>
#include <memory>
#include <set>
#include <unordered_map>

#include <fmt/format.h>
#include <nlohmann/json.hpp>
#include <toml++/toml.h>

#include "imbue/analysis/characterization.h"
#include "imbue/io/coding.h"
#include "imbue/io/files.h"
#include "imbue/io/table_reader.h"
#include "imbue/train/run.h"

namespace imbue {
namespace {

namespace fs = std::filesystem;

// A sweep file or its base config is a few kilobytes; this is far beyond any.
constexpr uint64_t kMaxSweepFileBytes = 16 << 20;

// A TOML value as the text an override takes ("0.5", "\"full\"", "[0, 0.6, 0.4]").
std::string ValueText(const toml::node& node, const std::string& where) {
  if (const auto* v = node.as_integer()) return std::to_string(v->get());
  if (const auto* v = node.as_floating_point()) return TomlReal(v->get());
  if (const auto* v = node.as_boolean()) return v->get() ? "true" : "false";
  if (const auto* v = node.as_string()) return TomlString(v->get());
  if (const auto* array = node.as_array()) {
    std::string text = "[";
    for (size_t i = 0; i < array->size(); ++i) text += (i ? ", " : "") + ValueText(*array->get(i), where);
    return text + "]";
  }
  throw ConfigError(fmt::format("{}{}: a sweep value must be a number, string, boolean or array", where,
                                Where(node)));
}

bool PlainNameByte(char c) {
  return (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') || c == '.' || c == '-' ||
         c == '+' || c == '_';
}

// A string's bytes in a directory name: plain ones as they are, every other
// as %XX ('%' included, so that the escape is undone unambiguously; '_' too
// within an array, where it separates the elements).
std::string EscapeName(std::string_view text, bool in_array) {
  std::string out;
  for (const char c : text) {
    if (PlainNameByte(c) && !(in_array && c == '_')) {
      out += c;
    } else {
      out += fmt::format("%{:02X}", static_cast<unsigned char>(c));
    }
  }
  return out;
}

// A value as it appears in a directory name (ValueNameText). Numbers and
// booleans are their TOML text, which holds only plain bytes; an array's
// elements are joined by '_', an inner array's put in ( ), which no
// string's name holds.
std::string NodeNameText(const toml::node& node, int depth) {
  if (const auto* v = node.as_string()) return EscapeName(v->get(), depth > 0);
  if (const auto* array = node.as_array()) {
    std::string inner;
    for (size_t i = 0; i < array->size(); ++i) inner += (i ? "_" : "") + NodeNameText(*array->get(i), depth + 1);
    return depth == 0 ? inner : "(" + inner + ")";
  }
  return EscapeName(ValueText(node, "value"), depth > 0);
}

// A key as it appears in a directory name: as earlier sweeps named it, no
// quotes, brackets or spaces ("agents0.prior"), anything else unusual as '~'.
std::string KeyNameText(const std::string& key) {
  std::string out;
  for (const char c : key) {
    if (c == '"' || c == '[' || c == ']' || c == ' ') continue;
    out += PlainNameByte(c) ? c : '~';
  }
  return out.empty() ? "empty" : out;
}

std::string LastPart(const std::string& key) {
  const size_t dot = key.rfind('.');
  return dot == std::string::npos ? key : key.substr(dot + 1);
}

// One axis from a key and its list.
void ReadAxisList(const std::string& key, const toml::node& node, const std::string& where, SweepAxis& axis) {
  if (key.empty()) throw ConfigError(fmt::format("'{}'{}: an empty key, which no config has", where, Where(node)));
  const toml::array* list = node.as_array();
  if (list == nullptr || list->empty()) {
    throw ConfigError(fmt::format("'{}.{}'{}: expected a non-empty list of the values to sweep", where, key,
                                  Where(node)));
  }
  if (static_cast<int64_t>(list->size()) > kMaxSweepPoints) {
    throw ConfigError(fmt::format("'{}.{}'{}: {} values, more than the {} points a sweep may have", where, key,
                                  Where(node), list->size(), kMaxSweepPoints));
  }
  if (!axis.values.empty() && axis.values.size() != list->size()) {
    throw ConfigError(fmt::format("'{}.{}'{}: {} values, but the zipped keys before it have {}", where, key,
                                  Where(node), list->size(), axis.values.size()));
  }
  axis.values.resize(list->size());
  axis.names.resize(list->size());
  axis.keys.push_back(key);
  for (size_t i = 0; i < list->size(); ++i) {
    axis.values[i].push_back(ValueText(*list->get(i), fmt::format("'{}.{}'", where, key)));
    axis.names[i].push_back(NodeNameText(*list->get(i), 0));
  }
}

// The axis's i-th values as one part of a point's name: "lambda=0.5" or, zipped, "prior=0_0.6_0.4,name=mild".
std::string AxisNamePart(const SweepAxis& axis, size_t i) {
  std::string part;
  for (size_t k = 0; k < axis.keys.size(); ++k) {
    part += (k ? "," : "") + axis.labels[k] + "=" + axis.names[i][k];
  }
  return part;
}

std::string AxisValuesText(const SweepAxis& axis, size_t i) {
  std::string text;
  for (size_t k = 0; k < axis.keys.size(); ++k) text += (k ? ", " : "") + axis.keys[k] + " = " + axis.values[i][k];
  return text;
}

// Labels for every key (the last part of the key where no other key shares
// it), then per axis: no value twice, no two values one name. Distinct labels
// and distinct names within each axis give distinct point names: a name is
// the axes' parts in order, and neither '=' nor ',' is in any label or value
// name.
void NameAxes(std::vector<SweepAxis>& axes) {
  std::map<std::string, int> last_part_uses;
  for (const SweepAxis& axis : axes) {
    for (const std::string& key : axis.keys) ++last_part_uses[LastPart(key)];
  }
  std::map<std::string, std::string> label_owner;
  for (SweepAxis& axis : axes) {
    axis.labels.clear();
    for (const std::string& key : axis.keys) {
      // Through KeyNameText either way: a key is any TOML string until its point's config is read.
      const std::string label = KeyNameText(last_part_uses[LastPart(key)] == 1 ? LastPart(key) : key);
      const auto [it, fresh] = label_owner.emplace(label, key);
      if (!fresh) {
        throw ConfigError(fmt::format("the keys '{}' and '{}' would both be named '{}' in a point's directory "
                                      "name; sweep each key once, spelled one way",
                                      it->second, key, label));
      }
      axis.labels.push_back(label);
    }
  }
  for (const SweepAxis& axis : axes) {
    std::unordered_map<std::string, size_t> seen;
    for (size_t i = 0; i < axis.values.size(); ++i) {
      const auto [it, fresh] = seen.emplace(AxisNamePart(axis, i), i);
      if (fresh) continue;
      const size_t first = it->second;
      if (axis.values[first] == axis.values[i]) {
        throw ConfigError(fmt::format("'{}': the value {} is listed twice (values {} and {}); each point must "
                                      "be a run of its own",
                                      fmt::join(axis.keys, "', '"), AxisValuesText(axis, i), first + 1, i + 1));
      }
      throw ConfigError(fmt::format("'{}': the values {} (value {}) and {} (value {}) would share one point "
                                    "directory, '{}'; make them differ as text, not only in type",
                                    fmt::join(axis.keys, "', '"), AxisValuesText(axis, first), first + 1,
                                    AxisValuesText(axis, i), i + 1, it->first));
    }
  }
}

// The number of points, or a refusal naming the axes, computed without
// overflow: it stops multiplying past the bound.
int64_t CountPoints(const std::vector<SweepAxis>& axes) {
  int64_t total = 1;
  bool over = false;
  long double estimate = 1;
  for (const SweepAxis& axis : axes) {
    estimate *= axis.size();
    if (over || total > kMaxSweepPoints / axis.size()) {
      over = true;
    } else {
      total *= axis.size();
    }
  }
  if (over || total > kMaxSweepPoints) {
    std::vector<std::string> sizes;
    for (const SweepAxis& axis : axes) sizes.push_back(fmt::format("{} ({})", fmt::join(axis.keys, "+"), axis.size()));
    throw ConfigError(fmt::format(
        "{} = {:.3g} points, more than the {} a sweep may have: shorten the lists or split the sweep into several "
        "files (each with its own --out)",
        fmt::join(sizes, " x "), static_cast<double>(estimate), kMaxSweepPoints));
  }
  return total;
}

// A file the sweep reads: a regular file (a FIFO would block, a device never
// end) of a sweep file's size at most.
StatusOr<std::string> ReadSweepInput(const std::string& path, const char* what) {
  std::error_code ec;
  const fs::file_status status = fs::status(path, ec);
  if (ec || !fs::exists(status)) {
    return Status::Error(fmt::format("{}: no such {}{}", path, what, ec ? " (" + ec.message() + ")" : ""));
  }
  if (fs::is_directory(status)) return Status::Error(fmt::format("{}: is a directory, not a {}", path, what));
  if (!fs::is_regular_file(status)) return Status::Error(fmt::format("{}: is not a regular file, not a {}", path, what));
  const uintmax_t size = fs::file_size(path, ec);
  if (!ec && size > kMaxSweepFileBytes) {
    return Status::Error(fmt::format("{}: {} bytes, larger than any {} ({} at most)", path, size, what,
                                     kMaxSweepFileBytes));
  }
  return ReadFile(path);
}

// A TOML document's values by dotted key, in the document's order: tables'
// keys joined by '.', an array of tables' by [i] ("agents[1].prior"), other
// values as their TOML text.
void FlattenToml(const toml::table& table, const std::string& prefix,
                 std::vector<std::pair<std::string, std::string>>& out) {
  for (auto&& [key, node] : table) {
    const std::string path = prefix.empty() ? std::string(key.str()) : prefix + "." + std::string(key.str());
    if (const toml::table* inner = node.as_table()) {
      FlattenToml(*inner, path, out);
    } else if (node.is_array_of_tables()) {
      const toml::array& array = *node.as_array();
      for (size_t i = 0; i < array.size(); ++i) FlattenToml(*array[i].as_table(), fmt::format("{}[{}]", path, i), out);
    } else {
      try {
        out.emplace_back(path, ValueText(node, path));
      } catch (const ConfigError&) {
        out.emplace_back(path, "(a value of another kind)");
      }
    }
  }
}

// The first setting in which two configs' TOML differ: "KEY is A there, B in
// this sweep"; empty where they are equal.
std::string FirstDifference(const std::string& there, const std::string& here) {
  std::vector<std::pair<std::string, std::string>> a, b;
  try {
    FlattenToml(toml::parse(there), "", a);
    FlattenToml(toml::parse(here), "", b);
  } catch (const toml::parse_error&) {
    return there == here ? "" : "the configs differ";
  }
  const std::map<std::string, std::string> old_values(a.begin(), a.end());
  const std::map<std::string, std::string> new_values(b.begin(), b.end());
  for (const auto& [key, value] : b) {
    const auto it = old_values.find(key);
    if (it == old_values.end()) return fmt::format("{} is not set there, {} in this sweep", key, value);
    if (it->second != value) return fmt::format("{} is {} there, {} in this sweep", key, it->second, value);
  }
  for (const auto& [key, value] : a) {
    if (!new_values.count(key)) return fmt::format("{} is {} there, not set in this sweep", key, value);
  }
  return there == here ? "" : "the configs differ in their text";
}

bool Exists(const fs::path& path) {
  std::error_code ec;
  return fs::exists(fs::symlink_status(path, ec));
}

std::string ErrnoText(int error) { return std::strerror(error); }

// The sweep's hold on a point: an exclusive flock(2) on RUN/point.lock from
// the reading of the point's state to the writing of its record. The file is
// never opened through a symbolic link and must be a regular file; one
// replaced or deleted while it was being locked is locked again, so two
// holders never hold two files of one name.
class PointLock {
 public:
  // The lock; nullptr with *busy set where another process holds it; an
  // error naming the file otherwise.
  static StatusOr<std::unique_ptr<PointLock>> Acquire(const fs::path& dir, bool* busy) {
    *busy = false;
    const std::string path = (dir / "point.lock").string();
    for (int attempt = 0; attempt < 3; ++attempt) {
      const int fd = ::open(path.c_str(), O_RDWR | O_CREAT | O_NOFOLLOW | O_NONBLOCK | O_CLOEXEC, 0644);
      if (fd < 0) {
        const int error = errno;
        return Status::Error(fmt::format("{}: cannot open the point's lock: {}", path,
                                         error == ELOOP ? "it is a symbolic link" : ErrnoText(error)));
      }
      struct stat held {};
      if (::fstat(fd, &held) != 0 || !S_ISREG(held.st_mode)) {
        ::close(fd);
        return Status::Error(fmt::format("{}: is not a regular file", path));
      }
      if (::flock(fd, LOCK_EX | LOCK_NB) != 0) {
        const int error = errno;
        ::close(fd);
        if (error == EWOULDBLOCK) {
          *busy = true;
          return std::unique_ptr<PointLock>();
        }
        return Status::Error(fmt::format("{}: cannot lock: {}", path, ErrnoText(error)));
      }
      struct stat named {};
      if (::lstat(path.c_str(), &named) == 0 && named.st_dev == held.st_dev && named.st_ino == held.st_ino) {
        return std::unique_ptr<PointLock>(new PointLock(fd));
      }
      ::close(fd);  // Replaced while it was locked: lock the file that now has the name.
    }
    return Status::Error(fmt::format("{}: replaced each time it was locked", path));
  }
  ~PointLock() { ::close(fd_); }
  PointLock(const PointLock&) = delete;
  PointLock& operator=(const PointLock&) = delete;

 private:
  explicit PointLock(int fd) : fd_(fd) {}
  int fd_;
};

// Whether another process holds RUN/lock (train's RunDirectoryLock): an
// `imbue train --resume` of the point's directory, say. Changes nothing in
// the file.
bool RunLockHeld(const fs::path& dir) {
  const int fd = ::open((dir / "lock").c_str(), O_RDWR | O_NOFOLLOW | O_NONBLOCK | O_CLOEXEC);
  if (fd < 0) return false;
  struct stat info {};
  bool held = false;
  if (::fstat(fd, &info) == 0 && S_ISREG(info.st_mode)) {
    if (::flock(fd, LOCK_EX | LOCK_NB) == 0) {
      ::flock(fd, LOCK_UN);
    } else {
      held = errno == EWOULDBLOCK;
    }
  }
  ::close(fd);
  return held;
}

StatusOr<nlohmann::json> ReadPointRecord(const fs::path& dir) {
  const fs::path path = dir / "point.json";
  if (!Exists(path)) return Status::Error(fmt::format("{}: no such file", path.string()));
  std::error_code ec;
  if (!fs::is_regular_file(fs::symlink_status(path, ec))) {
    return Status::Error(fmt::format("{}: not a regular file", path.string()));
  }
  const StatusOr<std::string> text = ReadFile(path.string());
  if (!text.ok()) return text.status();
  nlohmann::json parsed = nlohmann::json::parse(*text, nullptr, /*allow_exceptions=*/false);
  if (!parsed.is_object()) return Status::Error(fmt::format("{}: not a point record", path.string()));
  return parsed;
}

std::string StringField(const nlohmann::json& object, const char* key) {
  const auto it = object.find(key);
  return it != object.end() && it->is_string() ? it->get<std::string>() : std::string();
}

fs::path PointDir(const std::string& sweep_dir, const SweepPoint& point) { return fs::path(sweep_dir) / point.name; }

Status WritePointRecord(const fs::path& dir, const SweepPoint& point, const PointIdentity* identity,
                        const std::string& status, const std::string& error, double seconds) {
  nlohmann::json values = nlohmann::json::object();
  for (const auto& [key, value] : point.values) values[key] = value;
  nlohmann::json record = {{"index", point.index}, {"name", point.name}, {"values", values},
                           {"status", status},     {"error", error},     {"seconds", seconds}};
  if (identity != nullptr) {
    record["config_digest"] = DigestText(identity->digest);
    record["eval"] = {{"episodes", identity->eval_episodes}, {"seed", identity->eval_seed}};
  }
  const std::string text = record.dump(2, ' ', false, nlohmann::json::error_handler_t::replace) + "\n";
  return WriteFileAtomically((dir / "point.json").string(), text);
}

// A point's identity from its config, parsed once: CheckSweepPoints has it at hand.
PointIdentity IdentityOf(const SweepSpec& spec, const RunConfig& config) {
  PointIdentity identity;
  identity.config_toml = RunConfigToToml(config);
  identity.eval_episodes = spec.eval_episodes;
  identity.eval_seed = spec.eval_seed;
  identity.digest = HashBytes(fmt::format("{}\n# sweep evaluation: {} episodes, seed {}\n", identity.config_toml,
                                          identity.eval_episodes, identity.eval_seed));
  return identity;
}

}  // namespace

std::string ValueNameText(std::string_view toml_text) {
  const toml::table table = toml::parse("v = " + std::string(toml_text));
  return NodeNameText(*table.get("v"), 0);
}

StatusOr<SweepSpec> ParseSweep(std::string_view text, const std::string& path,
                               const std::vector<ConfigOverride>& extra_sets) {
  SweepSpec spec;
  spec.path = path;
  toml::table root;
  try {
    root = toml::parse(text, path);
  } catch (const toml::parse_error& error) {
    return Status::Error(fmt::format("{}: line {}, column {}: {}", path, error.source().begin.line,
                                     error.source().begin.column, error.description()));
  }
  try {
    TableReader reader(root, "");
    std::string base;
    reader.String("base", &base);
    if (base.empty()) throw ConfigError("'base' is missing: the config every point starts from");
    const fs::path base_path = fs::path(base).is_absolute() ? fs::path(base) : fs::path(path).parent_path() / base;
    spec.base_config_path = base_path.lexically_normal().string();
    if (const toml::node* node = reader.Find("set")) {
      if (!node->is_table()) throw ConfigError(fmt::format("'set'{}: expected a table of config keys", Where(*node)));
      for (auto&& [key, value] : *node->as_table()) {
        spec.sets.push_back({std::string(key.str()), ValueText(value, fmt::format("'set.{}'", key.str()))});
      }
    }
    for (const ConfigOverride& set : extra_sets) spec.sets.push_back(set);
    std::set<std::string> swept;
    if (const toml::node* node = reader.Find("axes")) {
      if (!node->is_table()) throw ConfigError(fmt::format("'axes'{}: expected a table of key = [values]", Where(*node)));
      for (auto&& [key, value] : *node->as_table()) {
        SweepAxis axis;
        ReadAxisList(std::string(key.str()), value, "axes", axis);
        swept.insert(std::string(key.str()));
        spec.axes.push_back(std::move(axis));
      }
    }
    if (const toml::node* node = reader.Find("zip")) {
      if (!node->is_array_of_tables()) throw ConfigError(fmt::format("'zip'{}: expected [[zip]] tables", Where(*node)));
      const toml::array& groups = *node->as_array();
      for (size_t g = 0; g < groups.size(); ++g) {
        SweepAxis axis;
        for (auto&& [key, value] : *groups[g].as_table()) {
          if (!swept.insert(std::string(key.str())).second) {
            throw ConfigError(fmt::format("'zip[{}].{}': the key is swept twice", g, key.str()));
          }
          ReadAxisList(std::string(key.str()), value, fmt::format("zip[{}]", g), axis);
        }
        if (axis.keys.empty()) throw ConfigError(fmt::format("'zip[{}]': an empty table", g));
        spec.axes.push_back(std::move(axis));
      }
    }
    if (spec.axes.empty()) throw ConfigError("no [axes] and no [[zip]]: nothing to sweep");
    if (swept.size() > static_cast<size_t>(kMaxSweptKeys)) {
      throw ConfigError(fmt::format("{} swept keys, more than the {} a sweep may have", swept.size(), kMaxSweptKeys));
    }
    spec.points = CountPoints(spec.axes);
    NameAxes(spec.axes);
    if (const toml::node* node = reader.Find("eval")) {
      if (!node->is_table()) throw ConfigError(fmt::format("'eval'{}: expected a table", Where(*node)));
      TableReader eval(*node->as_table(), "eval");
      eval.Int("episodes", &spec.eval_episodes, 1, 100000000);
      eval.Seed("seed", &spec.eval_seed);
      eval.RejectUnknownKeys();
    }
    reader.RejectUnknownKeys();
  } catch (const ConfigError& error) {
    return Status::Error(fmt::format("{}: {}", path, error.what()));
  }
  return spec;
}

StatusOr<SweepSpec> LoadSweep(const std::string& path, const std::vector<ConfigOverride>& extra_sets,
                              bool check_points) {
  const StatusOr<std::string> text = ReadSweepInput(path, "sweep file");
  if (!text.ok()) return text.status();
  StatusOr<SweepSpec> spec = ParseSweep(*text, path, extra_sets);
  if (!spec.ok()) return spec;
  StatusOr<std::string> base = ReadSweepInput(spec->base_config_path, "base config");
  if (!base.ok()) return Status::Error(fmt::format("{}: base: {}", path, base.message()));
  spec->base_config_text = std::move(*base);
  if (check_points) IMBUE_RETURN_IF_ERROR(CheckSweepPoints(*spec));
  return spec;
}

Status CheckSweepPoints(SweepSpec& spec) {
  spec.digests.assign(static_cast<size_t>(spec.points), 0);
  std::unordered_map<uint64_t, int64_t> first_of_digest;
  for (int64_t index = 0; index < spec.points; ++index) {
    const SweepPoint point = SweepPointAt(spec, index);
    const StatusOr<RunConfig> config = SweepPointConfig(spec, point);
    if (!config.ok()) return Status::Error(fmt::format("{}: point {}: {}", spec.path, point.name, config.message()));
    spec.threads_per_run = std::max(spec.threads_per_run, ThreadsPerRun(*config));
    const PointIdentity identity = IdentityOf(spec, *config);
    spec.digests[static_cast<size_t>(index)] = identity.digest;
    const auto [it, fresh] = first_of_digest.emplace(identity.digest, index);
    if (fresh) continue;
    // A digest met twice: compared in full, as a digest may (very rarely) be shared.
    const SweepPoint other = SweepPointAt(spec, it->second);
    const StatusOr<PointIdentity> other_identity = ResolvePointIdentity(spec, other);
    if (other_identity.ok() && other_identity->config_toml == identity.config_toml) {
      return Status::Error(fmt::format(
          "{}: points {} ({}) and {} ({}) are the same run: their configs are identical (a value written two ways, "
          "as 1 and 1.0, or a key another swept key overrides); each point must be a run of its own",
          spec.path, other.index, other.name, point.index, point.name));
    }
  }
  return OkStatus();
}

SweepPoint SweepPointAt(const SweepSpec& spec, int64_t index) {
  SweepPoint point;
  point.index = static_cast<int>(index);
  point.overrides = spec.sets;
  // Mixed radix, the last axis fastest.
  std::vector<size_t> digits(spec.axes.size());
  int64_t rest = index;
  for (size_t a = spec.axes.size(); a-- > 0;) {
    digits[a] = static_cast<size_t>(rest % spec.axes[a].size());
    rest /= spec.axes[a].size();
  }
  for (size_t a = 0; a < spec.axes.size(); ++a) {
    const SweepAxis& axis = spec.axes[a];
    for (size_t k = 0; k < axis.keys.size(); ++k) {
      point.values.emplace_back(axis.keys[k], axis.values[digits[a]][k]);
      point.overrides.push_back({axis.keys[k], axis.values[digits[a]][k]});
    }
    point.name += (point.name.empty() ? "" : ",") + AxisNamePart(axis, digits[a]);
  }
  return point;
}

std::vector<SweepPoint> ExpandSweep(const SweepSpec& spec) {
  std::vector<SweepPoint> points;
  points.reserve(static_cast<size_t>(spec.points));
  for (int64_t index = 0; index < spec.points; ++index) points.push_back(SweepPointAt(spec, index));
  return points;
}

StatusOr<RunConfig> SweepPointConfig(const SweepSpec& spec, const SweepPoint& point) {
  return ParseRunConfig(spec.base_config_text, spec.base_config_path, point.overrides);
}

std::string DigestText(uint64_t digest) { return fmt::format("{:016x}", digest); }


StatusOr<PointIdentity> ResolvePointIdentity(const SweepSpec& spec, const SweepPoint& point) {
  const StatusOr<RunConfig> config = SweepPointConfig(spec, point);
  if (!config.ok()) return config.status();
  return IdentityOf(spec, *config);
}

Status CheckPointIdentity(const std::string& sweep_dir, const SweepPoint& point, const PointIdentity& identity) {
  const fs::path dir = PointDir(sweep_dir, point);
  const PointState state = ReadPointState(sweep_dir, point);
  if (state == PointState::kNew || state == PointState::kFailed) return OkStatus();
  auto changed = [&](const std::string& difference) {
    return Status::Error(fmt::format(
        "point {} ({}) holds a run of other settings: {}; its results would be reported as this sweep's. Remove "
        "{} or pass --rerun-changed to run it under this sweep, or give this sweep another --out",
        point.index, point.name, difference, dir.string()));
  };
  if (state == PointState::kFinished) {
    const StatusOr<nlohmann::json> record = ReadPointRecord(dir);
    if (!record.ok()) return OkStatus();  // Not finished after all: read as such when it runs.
    const std::string digest = StringField(*record, "config_digest");
    if (digest == DigestText(identity.digest)) return OkStatus();
    const auto eval = record->find("eval");
    if (eval != record->end() && eval->is_object()) {
      const nlohmann::json episodes = eval->value("episodes", nlohmann::json());
      const nlohmann::json seed = eval->value("seed", nlohmann::json());
      if (episodes != nlohmann::json(identity.eval_episodes)) {
        return changed(fmt::format("eval.episodes is {} there, {} in this sweep", episodes.dump(),
                                   identity.eval_episodes));
      }
      if (seed != nlohmann::json(identity.eval_seed)) {
        return changed(fmt::format("eval.seed is {} there, {} in this sweep", seed.dump(), identity.eval_seed));
      }
    }
    const StatusOr<RunConfig> there = LoadRunDirectoryConfig(dir.string());
    if (!there.ok()) {
      return changed(fmt::format("its point.json records {} digest {} (this sweep's is {}) and its config cannot "
                                 "be read to name the setting ({})",
                                 digest.empty() ? "no config" : "config", digest.empty() ? "" : digest,
                                 DigestText(identity.digest), there.message()));
    }
    const std::string difference = FirstDifference(RunConfigToToml(*there), identity.config_toml);
    // A point.json of an earlier binary records no digest: its config decides.
    if (difference.empty() && digest.empty()) return OkStatus();
    return changed(difference.empty() ? fmt::format("its recorded digest {} is not this sweep's {}", digest,
                                                    DigestText(identity.digest))
                                      : difference);
  }
  // Interrupted: config.toml is the config the run goes on with.
  const StatusOr<RunConfig> there = LoadRunDirectoryConfig(dir.string());
  if (!there.ok()) return OkStatus();  // Its resume names the problem, and the point fails.
  const std::string difference = FirstDifference(RunConfigToToml(*there), identity.config_toml);
  return difference.empty() ? OkStatus() : changed(difference);
}

PointState ReadPointState(const std::string& sweep_dir, const SweepPoint& point) {
  const fs::path dir = PointDir(sweep_dir, point);
  const StatusOr<nlohmann::json> record = ReadPointRecord(dir);
  if (record.ok()) {
    const std::string status = StringField(*record, "status");
    if (status == "done") return PointState::kFinished;
    if (status == "failed") return PointState::kFailed;
  }
  if (Exists(dir / "config.toml")) return PointState::kInterrupted;
  return PointState::kNew;
}

bool PointIsRunning(const std::string& sweep_dir, const SweepPoint& point) {
  const fs::path dir = PointDir(sweep_dir, point);
  if (!Exists(dir / "point.lock")) return false;
  bool busy = false;
  const StatusOr<std::unique_ptr<PointLock>> lock = PointLock::Acquire(dir, &busy);
  return busy || RunLockHeld(dir);
}

PointResult RunSweepPoint(const SweepSpec& spec, const SweepPoint& point, const std::string& sweep_dir,
                          const PointRunOptions& options) {
  PointResult result;
  const fs::path dir = PointDir(sweep_dir, point);
  const auto start = std::chrono::steady_clock::now();
  auto seconds = [&] { return std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count(); };
  // Without a record: where the directory is not the point's own to write.
  auto fail_unwritten = [&](const std::string& error) {
    result.outcome = PointResult::kFailed;
    result.error = error;
    result.seconds = seconds();
    return result;
  };
  std::unique_ptr<PointLock> held;
  std::unique_ptr<PointIdentity> identity;
  auto fail = [&](const std::string& error) {
    fail_unwritten(error);
    // Only while this process holds the point: never over another's run or record.
    if (held != nullptr) (void)WritePointRecord(dir, point, identity.get(), "failed", error, result.seconds);
    return result;
  };
  auto busy = [&](const std::string& who) {
    result.outcome = PointResult::kBusy;
    result.error = who;
    result.seconds = seconds();
    return result;
  };
  try {
    std::error_code ec;
    const fs::file_status link = fs::symlink_status(dir, ec);
    if (ec && ec != std::errc::no_such_file_or_directory) {
      return fail_unwritten(fmt::format("{}: cannot look at the point's directory: {}", dir.string(), ec.message()));
    }
    if (fs::is_symlink(link)) {
      return fail_unwritten(fmt::format("{}: is a symbolic link; a point's directory must be a directory of the "
                                        "sweep's own",
                                        dir.string()));
    }
    if (fs::exists(link) && !fs::is_directory(link)) {
      return fail_unwritten(fmt::format("{}: is not a directory; the point's run directory must go there",
                                        dir.string()));
    }
    fs::create_directories(dir, ec);
    if (ec) return fail_unwritten(fmt::format("{}: cannot create the point's directory: {}", dir.string(), ec.message()));
    bool taken = false;
    StatusOr<std::unique_ptr<PointLock>> lock = PointLock::Acquire(dir, &taken);
    if (!lock.ok()) return fail_unwritten(lock.message());
    if (taken) return busy("another sweep is running it");
    held = std::move(*lock);
    if (RunLockHeld(dir)) return busy(fmt::format("another process holds {}", (dir / "lock").string()));

    const StatusOr<PointIdentity> resolved = ResolvePointIdentity(spec, point);
    if (!resolved.ok()) return fail(resolved.message());
    identity = std::make_unique<PointIdentity>(*resolved);
    PointState state = ReadPointState(sweep_dir, point);
    const Status same = CheckPointIdentity(sweep_dir, point, *identity);
    if (!same.ok()) {
      if (!options.rerun_changed) {
        result.outcome = PointResult::kChanged;
        result.error = same.message();
        result.seconds = seconds();
        return result;
      }
      // Trained again from its start: its old record goes first, so that an
      // interruption cannot leave it beside the new run.
      fs::remove(dir / "point.json", ec);
      if (ec) return fail(fmt::format("{}: cannot remove: {}", (dir / "point.json").string(), ec.message()));
      state = PointState::kNew;
    }
    if (state == PointState::kFinished) {
      result.outcome = PointResult::kSkipped;
      return result;
    }
    TrainOptions train;
    train.on_iteration = [&](const IterationMetrics&, const RunProgress&) {
      return !options.should_stop || !options.should_stop();
    };
    StatusOr<TrainOutcome> trained = Status::Error("not run");
    if (state == PointState::kInterrupted) {
      result.outcome = PointResult::kResumed;
      trained = ResumeRunDirectory(dir.string(), train);
    } else {
      // A new point, a failed one tried again, or a changed one under rerun_changed: from its start.
      const StatusOr<RunConfig> config = SweepPointConfig(spec, point);
      if (!config.ok()) return fail(config.message());
      train.overwrite = true;
      trained = TrainToDirectory(*config, dir.string(), train);
    }
    if (!trained.ok()) {
      // An `imbue train` of the directory began between the check and the run.
      if (RunLockHeld(dir)) return busy(fmt::format("another process holds {}", (dir / "lock").string()));
      return fail(trained.message());
    }
    if (trained->stopped) {
      result.outcome = PointResult::kStopped;
      result.seconds = seconds();
      return result;
    }
    StatusOr<LoadedRun> run = LoadRunDirectory(dir.string());
    if (!run.ok()) return fail(run.message());
    EvaluationOptions evaluation;
    evaluation.episodes = spec.eval_episodes;
    evaluation.seed = spec.eval_seed;
    evaluation.gamma = run->config.algo.gamma;
    const Characterization characterization = Characterize(*run->maddpg, *run->config.env, evaluation);
    const Status written =
        WriteFileAtomically((dir / "evaluation.json").string(), ToJson(characterization).dump(2) + "\n");
    if (!written.ok()) return fail(written.message());
    result.seconds = seconds();
    const Status marked = WritePointRecord(dir, point, identity.get(), "done", "", result.seconds);
    if (!marked.ok()) return fail(marked.message());
    return result;
  } catch (const std::exception& error) {
    // Memory, the file system, a library's own exception: the point fails, the sweep goes on.
    return fail(fmt::format("{}", error.what()));
  } catch (...) {
    return fail("an unknown exception");
  }
}

std::string SweepManifestText(const SweepSpec& spec) {
  nlohmann::json axes = nlohmann::json::array();
  for (const SweepAxis& axis : spec.axes) axes.push_back({{"keys", axis.keys}, {"size", axis.size()}});
  nlohmann::json list = nlohmann::json::array();
  const bool digests = static_cast<int64_t>(spec.digests.size()) == spec.points;
  for (int64_t index = 0; index < spec.points; ++index) {
    const SweepPoint point = SweepPointAt(spec, index);
    nlohmann::json values = nlohmann::json::object();
    for (const auto& [key, value] : point.values) values[key] = value;
    nlohmann::json entry = {{"index", point.index}, {"name", point.name}, {"values", values}};
    if (digests) entry["config_digest"] = DigestText(spec.digests[static_cast<size_t>(index)]);
    list.push_back(std::move(entry));
  }
  nlohmann::json sets = nlohmann::json::object();
  for (const ConfigOverride& set : spec.sets) sets[set.key] = set.value;
  const nlohmann::json manifest = {{"sweep", spec.path},
                                   {"base", spec.base_config_path},
                                   {"set", sets},
                                   {"axes", axes},
                                   {"eval", {{"episodes", spec.eval_episodes}, {"seed", spec.eval_seed}}},
                                   {"points", list}};
  // A value's text is the sweep file's, which TOML keeps valid UTF-8; replace
  // rather than throw, should a byte be otherwise.
  return manifest.dump(2, ' ', false, nlohmann::json::error_handler_t::replace) + "\n";
}

Status WriteSweepManifest(const SweepSpec& spec, const std::string& sweep_dir) {
  std::error_code ec;
  fs::create_directories(sweep_dir, ec);
  if (ec) return Status::Error(fmt::format("{}: cannot create the sweep directory: {}", sweep_dir, ec.message()));
  return WriteFileAtomically((fs::path(sweep_dir) / "sweep.json").string(), SweepManifestText(spec));
}

Status AppendSweepEvent(const std::string& sweep_dir, const SweepPoint& point, const std::string& event, int rank,
                        const std::string& detail) {
  const double now = std::chrono::duration<double>(std::chrono::system_clock::now().time_since_epoch()).count();
  nlohmann::json line = {{"point", point.name}, {"index", point.index}, {"event", event}, {"rank", rank},
                         {"time", now}};
  if (!detail.empty()) line["detail"] = detail;
  const std::string text = line.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace) + "\n";
  const std::string path = (fs::path(sweep_dir) / "sweep-log.jsonl").string();
  const int fd = ::open(path.c_str(), O_WRONLY | O_APPEND | O_CREAT | O_NOFOLLOW | O_NONBLOCK | O_CLOEXEC, 0644);
  if (fd < 0) {
    const int error = errno;
    return Status::Error(fmt::format("{}: cannot open: {}", path, error == ELOOP ? "it is a symbolic link"
                                                                                  : ErrnoText(error)));
  }
  struct stat info {};
  if (::fstat(fd, &info) != 0 || !S_ISREG(info.st_mode)) {
    ::close(fd);
    return Status::Error(fmt::format("{}: is not a regular file", path));
  }
  const ssize_t written = ::write(fd, text.data(), text.size());
  const int error = errno;
  ::close(fd);
  if (written != static_cast<ssize_t>(text.size())) {
    return Status::Error(fmt::format("{}: write failed: {}", path, written < 0 ? ErrnoText(error) : "short write"));
  }
  return OkStatus();
}

int ThreadsPerRun(const RunConfig& config) {
  return std::max({1, config.train.threads, config.algo.agent_threads, config.algo.batch_threads});
}

}  // namespace imbue
