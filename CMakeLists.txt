cmake_minimum_required(VERSION 3.20)
project(imbue VERSION 0.1.0 LANGUAGES CXX)

option(IMBUE_BUILD_TESTS "Build the unit tests" ON)
option(IMBUE_BUILD_BENCHMARKS "Build the Google Benchmark suite" OFF)
option(IMBUE_OPENMP "Use OpenMP threads (Eigen's products, agents side by side)" ON)
option(IMBUE_SANITIZE "Build with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)
option(IMBUE_NATIVE "Tune for this CPU (-march=native); the binary may not run elsewhere" OFF)
option(IMBUE_FUZZ "Build the libFuzzer targets in fuzz/ (clang only)" OFF)
option(IMBUE_PYTHON "Build the Python package (pybind11; scripts/build.sh turns it on)" OFF)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
include(GNUInstallDirs)
if(IMBUE_SANITIZE)
  # float-cast-overflow is not part of GCC's "undefined": a double beyond int's range cast to int.
  add_compile_options(-fsanitize=address,undefined,float-cast-overflow -fno-sanitize-recover=all
                      -fno-omit-frame-pointer)
  add_link_options(-fsanitize=address,undefined,float-cast-overflow)
endif()
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()
set(CMAKE_CXX_FLAGS_RELEASE "-O3 -DNDEBUG")

find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(fmt REQUIRED)
find_package(nlohmann_json 3 REQUIRED)
find_package(tomlplusplus REQUIRED)
find_package(CLI11 REQUIRED)

add_library(imbue
  src/core/thread_team.cc
  src/core/huge_page_heap.cc
  src/nn/matmul.cc
  src/nn/matmul_bf16.cc
  src/env/env.cc
  src/env/registry.cc
  src/env/vector_env.cc
  src/env/env_batch.cc
  src/env/grid/grid_navigation.cc
  src/env/grid/grid_batch.cc
  src/env/grid/grid_config.cc
  src/env/grid/grid_analysis.cc
  src/env/grid/shortest_path.cc
  src/env/grid/return_optimal.cc
  src/env/spread/spread.cc
  src/env/spread/spread_config.cc
  src/env/spread/spread_analysis.cc
  src/env/spread/spread_scripted.cc
  src/env/portfolio/market.cc
  src/env/portfolio/accounting.cc
  src/env/portfolio/baselines.cc
  src/env/portfolio/optimum.cc
  src/env/portfolio/portfolio.cc
  src/env/portfolio/portfolio_config.cc
  src/env/portfolio/portfolio_analysis.cc
  src/replay/replay_buffer.cc
  src/algo/exploration.cc
  src/algo/maddpg.cc
  src/io/table_reader.cc
  src/config/config.cc
  src/train/trainer.cc
  src/train/run.cc
  src/train/state.cc
  src/train/flops.cc
  src/train/memory.cc
  src/train/bench.cc
  src/train/stopping.cc
  src/sweep/sweep.cc
  src/sweep/report.cc
  src/io/coding.cc
  src/io/files.cc
  src/train/checkpoint.cc
  src/analysis/characterization.cc
  src/analysis/certify.cc
  src/analysis/bounds.cc
)
add_library(imbue::imbue ALIAS imbue)
# The spread environment follows PettingZoo's float64 arithmetic operation by
# operation: no fused multiply-adds (which -march=native would otherwise form).
set_source_files_properties(src/env/spread/spread.cc PROPERTIES COMPILE_OPTIONS -ffp-contract=off)
target_include_directories(imbue PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
  $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
# The public headers are C++20: a consumer of the installed package gets it too.
target_compile_features(imbue PUBLIC cxx_std_20)
# toml++ is public: an environment's [env] reader (env/registry.h) reads its table with it.
target_link_libraries(imbue
  PUBLIC Eigen3::Eigen fmt::fmt nlohmann_json::nlohmann_json tomlplusplus::tomlplusplus)
# xxhash.h is used header-only (XXH_INLINE_ALL): nothing to link.
target_compile_options(imbue PRIVATE -Wall -Wextra -Wno-maybe-uninitialized)
# Eigen's matrix products take their packing buffers from the stack up to this
# size instead of malloc/free per product: the update's 700-wide products need
# about 1.3 MB, and the heap round trip cost a third of the run time (perf).
target_compile_definitions(imbue PUBLIC EIGEN_STACK_ALLOCATION_LIMIT=4194304)
if(IMBUE_NATIVE)
  target_compile_options(imbue PUBLIC -march=native)
endif()
if(IMBUE_OPENMP)
  find_package(OpenMP REQUIRED)
  target_link_libraries(imbue PUBLIC OpenMP::OpenMP_CXX)
endif()
if(IMBUE_SANITIZE)
  # The build itself gets these from add_link_options above; a program linking
  # the installed (sanitized, static) library needs the runtimes as well.
  target_link_options(imbue INTERFACE
    $<INSTALL_INTERFACE:-fsanitize=address,undefined,float-cast-overflow>)
endif()

option(IMBUE_MPI "Share a sweep's points among MPI ranks (OpenMPI; scripts/build.sh turns it on)" OFF)
add_executable(imbue_cli
  apps/imbue/main.cc apps/imbue/cli.cc
  apps/imbue/train_command.cc apps/imbue/eval_command.cc apps/imbue/oracle_command.cc apps/imbue/plot_command.cc
  apps/imbue/inspect_command.cc apps/imbue/bench_command.cc apps/imbue/certify_command.cc apps/imbue/sweep_command.cc)
set_target_properties(imbue_cli PROPERTIES OUTPUT_NAME imbue)
target_link_libraries(imbue_cli PRIVATE imbue CLI11::CLI11)
if(IMBUE_MPI)
  find_package(MPI REQUIRED COMPONENTS CXX)
  target_link_libraries(imbue_cli PRIVATE MPI::MPI_CXX)
  target_compile_definitions(imbue_cli PRIVATE IMBUE_WITH_MPI)
endif()
# `imbue plot` falls back to python/imbue_plot.py of this source tree when the
# binary is neither installed nor in a build directory inside the tree.
target_compile_definitions(imbue_cli PRIVATE IMBUE_SOURCE_DIR="${PROJECT_SOURCE_DIR}")

include(cmake/install.cmake)
if(IMBUE_PYTHON)
  include(python/bindings.cmake)
endif()
# `pip install .` (pyproject.toml): scikit-build-core sets SKBUILD.
if(SKBUILD)
  include(python/wheel.cmake)
endif()

if(IMBUE_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/python/CMakeLists.txt)
    add_subdirectory(python)
  endif()
endif()

if(IMBUE_BUILD_BENCHMARKS)
  add_subdirectory(bench)
endif()

if(IMBUE_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
    message(FATAL_ERROR "IMBUE_FUZZ needs clang for libFuzzer, found ${CMAKE_CXX_COMPILER_ID}: "
                        "configure with CC=clang CXX=clang++ in a fresh build directory")
  endif()
  add_subdirectory(fuzz)
endif()
