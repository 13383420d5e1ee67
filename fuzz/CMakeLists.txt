# libFuzzer targets (README.md here). Only with -DIMBUE_FUZZ=ON and clang.

# The library and everything built on it get coverage instrumentation and the
# sanitizers; only the fuzz targets link libFuzzer's driver (-fsanitize=fuzzer).
# No recovery: a UBSan report must stop the fuzzer like a crash does.
target_compile_options(imbue PUBLIC -fsanitize=fuzzer-no-link,address,undefined -fno-sanitize-recover=undefined
                                    -fno-omit-frame-pointer)
target_link_options(imbue INTERFACE -fsanitize=address,undefined)
# The library's -Wno-maybe-uninitialized is GCC's; clang would warn about it in every file.
target_compile_options(imbue PRIVATE -Wno-unknown-warning-option)

# toml++ stays Debian's uninstrumented shared library, as in every other build
# (README.md here says why).

foreach(name config_fuzzer checkpoint_fuzzer returns_csv_fuzzer sweep_file_fuzzer report_inputs_fuzzer)
  add_executable(${name} ${name}.cc)
  target_link_libraries(${name} PRIVATE imbue)
  target_link_options(${name} PRIVATE -fsanitize=fuzzer)
  target_compile_options(${name} PRIVATE -Wall -Wextra)
  # The base config (config fuzzer's overrides, sweep file fuzzer's base) and the trainer's config (checkpoint fuzzer).
  target_compile_definitions(${name} PRIVATE IMBUE_FUZZ_CONFIG="${CMAKE_CURRENT_SOURCE_DIR}/checkpoint-fuzz.toml")
endforeach()
