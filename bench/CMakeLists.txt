# Google Benchmark programs: measured figures, kept apart from the tests.
find_package(benchmark REQUIRED)
add_executable(ldm-bench bench_planner.cpp bench_plant.cpp)
target_link_libraries(ldm-bench PRIVATE ldm_firmware ldm_plant benchmark::benchmark benchmark::benchmark_main)

# The long randomized planner sweep (>= 10^6 plans on the exact plant): `ldm-sweep`, see sweep.cpp.
add_executable(ldm-sweep sweep.cpp)
target_include_directories(ldm-sweep PRIVATE ${PROJECT_SOURCE_DIR}/tests/firmware)
find_package(CLI11 CONFIG REQUIRED)
target_link_libraries(ldm-sweep PRIVATE ldm_firmware ldm_plant ldm_analysis CLI11::CLI11)
