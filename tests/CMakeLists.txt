find_package(GTest REQUIRED)
include(GoogleTest)

add_executable(imbue_tests
  grid_navigation_test.cc
  shortest_path_test.cc
  layers_test.cc
  mlp_test.cc
  adam_test.cc
  losses_test.cc
  regularizer_test.cc
  exploration_test.cc
  replay_buffer_test.cc
  config_test.cc
  maddpg_test.cc
  determinism_test.cc
  cli_test.cc
  return_optimal_test.cc
  learning_test.cc
  divergence_test.cc
  fuzz_regression_test.cc
  checkpoint_test.cc
  resume_test.cc
  resume_cli_test.cc
  thread_team_test.cc
  matmul_test.cc
  matmul_bf16_test.cc
  bf16_act_test.cc
  bf16_packs_test.cc
  fused_step_test.cc
  memory_test.cc
  vector_env_test.cc
  files_test.cc
  sweep_test.cc
  certify_test.cc
)
target_include_directories(imbue_tests PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(imbue_tests PRIVATE imbue GTest::gtest_main nlohmann_json::nlohmann_json)
target_compile_options(imbue_tests PRIVATE -Wall -Wextra -Wno-maybe-uninitialized)
# The CLI tests run the real binary.
add_dependencies(imbue_tests imbue_cli)
target_compile_definitions(imbue_tests PRIVATE
  IMBUE_CLI_PATH="$<TARGET_FILE:imbue_cli>"
  IMBUE_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
gtest_discover_tests(imbue_tests DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 120 LABELS unit)

# Its own binary: it interposes the C allocator to count heap allocations.
if(NOT IMBUE_SANITIZE)
  add_executable(imbue_allocation_test allocation_test.cc)
  target_link_libraries(imbue_allocation_test PRIVATE imbue GTest::gtest_main)
  target_compile_definitions(imbue_allocation_test PRIVATE IMBUE_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
  gtest_discover_tests(imbue_allocation_test DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 120 LABELS unit)

  # Its own binary: it changes the process's malloc settings.
  add_executable(imbue_huge_page_heap_test huge_page_heap_test.cc)
  target_link_libraries(imbue_huge_page_heap_test PRIVATE imbue GTest::gtest_main)
  gtest_discover_tests(imbue_huge_page_heap_test DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 60 LABELS unit)
endif()

# SIGKILL, SIGTERM and SIGINT at random moments of real runs, each resumed and
# compared bit for bit with the run never interrupted (docs/reliability.md).
add_test(NAME kill_resume
  COMMAND /usr/bin/python3 ${PROJECT_SOURCE_DIR}/scripts/kill-resume-check.py
          --imbue $<TARGET_FILE:imbue_cli> --config ${PROJECT_SOURCE_DIR}/configs/paper-dual.toml
          --set train.iterations=40 train.checkpoint_interval=3 algo.hidden_width=64
          --trials 6 --signal-trials 2 --seed 7 --work ${CMAKE_CURRENT_BINARY_DIR}/kill-resume)
set_tests_properties(kill_resume PROPERTIES TIMEOUT 300 LABELS long)

# A disk that fills mid-run (a 2 MB tmpfs; skipped where it cannot be mounted).
add_test(NAME disk_full
  COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/disk_full_test.sh $<TARGET_FILE:imbue_cli>
          ${PROJECT_SOURCE_DIR}/configs/paper-single.toml)
set_tests_properties(disk_full PROPERTIES TIMEOUT 120 SKIP_RETURN_CODE 77 LABELS long)

# No #include runs back up the layers (scripts/check-layers.py), and the
# check refuses one that does.
add_test(NAME include_layers COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/layers_test.sh ${PROJECT_SOURCE_DIR})
set_tests_properties(include_layers PROPERTIES TIMEOUT 60 LABELS unit)

# A test program of the given sources whose tests matching long_filter are
# labelled long (run by the full suite) and the rest unit (quick).
function(imbue_test_program name long_filter)
  add_executable(${name} ${ARGN})
  target_include_directories(${name} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
  target_link_libraries(${name} PRIVATE imbue GTest::gtest_main)
  target_compile_options(${name} PRIVATE -Wall -Wextra -Wno-maybe-uninitialized)
  target_compile_definitions(${name} PRIVATE IMBUE_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
  # The build scripts/build.sh makes, which the checked-in reference digests come from.
  if(CMAKE_BUILD_TYPE STREQUAL "Release" AND IMBUE_NATIVE AND NOT IMBUE_SANITIZE)
    target_compile_definitions(${name} PRIVATE IMBUE_REFERENCE_BUILD)
  endif()
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 TEST_FILTER "-${long_filter}" PROPERTIES TIMEOUT 300 LABELS unit)
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 TEST_FILTER "${long_filter}" PROPERTIES TIMEOUT 900 LABELS long)
endfunction()

# The environment seam, through an environment that lives in the tests only
# (tests/envs/bandit): config, training, checkpoint, resume and evaluation.
# Long: resuming the checked-in format-2 runs to their 3000th iteration.
imbue_test_program(imbue_env_seam_tests "*ResumesToTheEnd*"
                   env_seam_test.cc golden_checkpoint_test.cc envs/bandit/bandit.cc)

# The installed package: layout, find_package(imbue) from a project of its own,
# and `imbue plot` from the installed prefix (label install).
add_subdirectory(install)

# The spread environment (PettingZoo's simple_spread_v3): hand-worked dynamics,
# rewards and observations, its [env] table, its state, exact trajectory replay.
# Long: short training runs of the two presets.
imbue_test_program(imbue_spread_tests "SpreadLearning.*" spread_test.cc spread_learning_test.cc)
# The bit-for-bit checks of spread's arithmetic recompute it here: unfused, as the environment is.
set_source_files_properties(spread_test.cc PROPERTIES COMPILE_OPTIONS -ffp-contract=off)

# The portfolio: its market (the calibration against its 12-month targets, the
# price index, the returns table's inflation column), the month's accounting,
# the environment, the constrained optimum (the dynamic program against brute
# force, constant mixes, the clairvoyant bound, the Hamilton filter), and the
# refusals by key. Long: short training runs of the presets.
imbue_test_program(imbue_portfolio_tests "PortfolioLearning.*" portfolio_test.cc portfolio_learning_test.cc
                   market_test.cc portfolio_optimum_test.cc)

# The character as a contract: the dual lambda, its config, what eval measures of it.
imbue_test_program(imbue_contract_tests "ContractLearning.*" contract_test.cc)

# imbue sweep and imbue report end to end: exactly-once points, kill and
# restart, a failing point, a Slurm array task, the report, and mpirun where
# the build has MPI.
add_test(NAME sweep_end_to_end
         COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/sweep/sweep_test.sh $<TARGET_FILE:imbue_cli> ${PROJECT_SOURCE_DIR})
set_tests_properties(sweep_end_to_end PROPERTIES LABELS "long;sweep" TIMEOUT 600)
# Issue 33's classes through the command line: a point of other settings
# refused, injective names, points that cannot be written, the grid's bound,
# two sweeps side by side, the report's inputs and its neutralized tables.
add_test(NAME sweep_trust
         COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/sweep/sweep_trust_test.sh $<TARGET_FILE:imbue_cli> ${PROJECT_SOURCE_DIR})
set_tests_properties(sweep_trust PROPERTIES LABELS "long;sweep" TIMEOUT 300)

# The stopping rule (train.stop_when): its keys, its check, a stopped run as the
# unstopped run's prefix, its summary, checkpoint and resume.
# Long: a small grid trained until it stops characterized, then evaluated.
imbue_test_program(imbue_stop_tests "StopLearning.*" stop_test.cc)
