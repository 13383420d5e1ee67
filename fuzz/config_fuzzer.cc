// libFuzzer target for the config parser. Any bytes given as TOML must give a
// config or an error, never a crash. A config that parses must also survive
// its own printing: checkpoints and `train --resume` compare configs as
// RunConfigToToml text, so that text must parse again and print back identically.
//
// The input's first line is also tried as a --set override on a fixed valid
// config: overrides rewrite the TOML tree before any key is validated.

#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <optional>
#include <string>

#include "imbue/config/config.h"

namespace {

std::string base_toml;  // fuzz/checkpoint-fuzz.toml as RunConfigToToml prints it: every key present.

[[noreturn]] void Fail(const char* what, const std::string& first, const std::string& second) {
  std::fprintf(stderr, "config_fuzzer: %s\n--- first ---\n%s\n--- second ---\n%s\n", what, first.c_str(),
               second.c_str());
  std::abort();
}

void Check(const imbue::ConfigResult& result) {
  if (!result.config) {
    if (result.error.empty()) Fail("rejected without a message", "", "");
    return;
  }
  const std::string printed = imbue::RunConfigToToml(*result.config);
  const imbue::ConfigResult again = imbue::ParseRunConfig(printed, "printed");
  if (!again.config) Fail("RunConfigToToml's text does not parse", printed, again.error);
  const std::string reprinted = imbue::RunConfigToToml(*again.config);
  if (reprinted != printed) Fail("RunConfigToToml's text prints back differently", printed, reprinted);
}

}  // namespace

extern "C" int LLVMFuzzerInitialize(int*, char***) {
  const imbue::ConfigResult base = imbue::LoadRunConfig(IMBUE_FUZZ_CONFIG);
  if (!base.config) {
    std::fprintf(stderr, "config_fuzzer: %s\n", base.error.c_str());
    std::exit(1);
  }
  base_toml = imbue::RunConfigToToml(*base.config);
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  Check(imbue::ParseRunConfig(text, "input"));

  std::string error;
  const std::optional<imbue::ConfigOverride> override = imbue::ParseOverride(text.substr(0, text.find('\n')), &error);
  if (!override) {
    if (error.empty()) Fail("override rejected without a message", text, "");
    return 0;
  }
  Check(imbue::ParseRunConfig(base_toml, "base", {*override}));
  return 0;
}
