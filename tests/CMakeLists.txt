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
)
target_include_directories(imbue_tests PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(imbue_tests PRIVATE imbue GTest::gtest_main nlohmann_json::nlohmann_json)
target_compile_options(imbue_tests PRIVATE -Wall -Wextra -Wno-maybe-uninitialized)
# The CLI tests run the real binary.
add_dependencies(imbue_tests imbue_cli)
target_compile_definitions(imbue_tests PRIVATE
  IMBUE_CLI_PATH="$<TARGET_FILE:imbue_cli>"
  IMBUE_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
gtest_discover_tests(imbue_tests DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 120)

# Its own binary: it interposes the C allocator to count heap allocations.
if(NOT IMBUE_SANITIZE)
  add_executable(imbue_allocation_test allocation_test.cc)
  target_link_libraries(imbue_allocation_test PRIVATE imbue GTest::gtest_main)
  target_compile_definitions(imbue_allocation_test PRIVATE IMBUE_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
  gtest_discover_tests(imbue_allocation_test DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 120)
endif()
