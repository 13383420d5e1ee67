#pragma once
// Reading one TOML table of a config: every key typed and range-checked, every
// key not asked for rejected with the closest known key. The config reader
// uses it for its tables, and each environment for its [env] table.
//
// A failure throws ConfigError with a message naming the dotted key path
// ("env.width") and the line and column; LoadRunConfig turns it into a Status.

#include <cstdint>
#include <stdexcept>
#include <string>
#include <vector>

#include <toml++/toml.h>

namespace imbue {

struct ConfigError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

// " (line L, column C)" of a node, or "" where it has no source (an override).
std::string Where(const toml::node& node);
std::string TypeName(const toml::node& node);
// A number node's value. Not value<double>(): it is empty for an integer beyond
// 2^53, which a double cannot hold exactly (every range check rejects those).
double NumberValue(const toml::node& node);

class TableReader {
 public:
  TableReader(const toml::table& table, std::string path) : table_(table), path_(std::move(path)) {}

  std::string KeyPath(const std::string& key) const { return path_.empty() ? key : path_ + "." + key; }
  const std::string& path() const { return path_; }

  // The node for key, or nullptr; either way the key becomes a known one.
  const toml::node* Find(const std::string& key);

  void Int(const std::string& key, int* out, long long min, long long max);
  void Seed(const std::string& key, uint64_t* out);
  // A real number; integers are accepted. Bounds are closed unless open_min/open_max.
  void Real(const std::string& key, double* out, double min, double max, bool open_min = false,
            bool open_max = false);
  // A real number the training arithmetic uses in float32 (Real's bounds, and
  // also refused where it is not 0 but rounds to 0 there, or rounds to infinity):
  // such a value would silently be another one, e.g. kl_floor = 1e-46 a floor of 0.
  void Float(const std::string& key, double* out, double min, double max, bool open_min = false,
             bool open_max = false);
  void String(const std::string& key, std::string* out);
  void Bool(const std::string& key, bool* out);

  // A string that must be one of choices; parse maps it to the enum.
  template <class E, class ParseFn>
  void Choice(const std::string& key, E* out, ParseFn parse, const std::vector<std::string>& choices) {
    const toml::node* node = Find(key);
    if (node == nullptr) return;
    std::string joined;
    for (const std::string& c : choices) joined += (joined.empty() ? "" : ", ") + ("\"" + c + "\"");
    if (!node->is_string()) Fail(key, *node, "one of " + joined);
    const std::string value = node->as_string()->get();
    if (!parse(value, out)) Fail(key, *node, "one of " + joined + ", got \"" + value + "\"");
  }

  // An array of numbers; expected_size 0 takes any length.
  std::vector<double> Numbers(const std::string& key, const toml::node& node, size_t expected_size);
  // An array of strings; expected_size 0 takes any length.
  std::vector<std::string> Strings(const std::string& key, const toml::node& node, size_t expected_size);

  const toml::table* Table(const std::string& key);

  // Every key that was not asked for is an error naming the closest known key.
  void RejectUnknownKeys() const;

  [[noreturn]] void Fail(const std::string& key, const toml::node& node, const std::string& expected) const;

  const toml::table& table() const { return table_; }

 private:
  const toml::table& table_;
  std::string path_;
  std::vector<std::string> known_;
};

// TOML text of values, for printing a resolved config back: a quoted string,
// a float in its shortest round-trip form ("0.6", not "0.59999999999999998"),
// an array of floats.
std::string TomlString(const std::string& value);
std::string TomlReal(double value);
std::string TomlReals(const std::vector<double>& values);

// Levenshtein distance, for "did you mean" suggestions.
int EditDistance(const std::string& a, const std::string& b);

}  // namespace imbue
