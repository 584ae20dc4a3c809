# Google Benchmark programs: measured figures, kept apart from the tests.
find_package(benchmark REQUIRED)
add_executable(ldm-bench bench_planner.cpp bench_plant.cpp)
target_link_libraries(ldm-bench PRIVATE ldm_firmware ldm_plant benchmark::benchmark benchmark::benchmark_main)
