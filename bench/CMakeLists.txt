find_package(benchmark REQUIRED)
add_executable(imbue_benchmarks imbue_benchmarks.cc)
target_link_libraries(imbue_benchmarks PRIVATE imbue benchmark::benchmark)
