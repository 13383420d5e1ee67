find_package(GTest REQUIRED)
include(GoogleTest)

add_executable(imbue_tests
  grid_navigation_test.cc
)
target_link_libraries(imbue_tests PRIVATE imbue GTest::gtest_main)
gtest_discover_tests(imbue_tests DISCOVERY_TIMEOUT 60)
