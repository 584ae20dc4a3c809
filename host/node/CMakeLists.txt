# ldm-node: a simulated driver node (the application and CAN node on the host plant, in real
# time, on a SocketCAN interface).
find_package(CLI11 CONFIG REQUIRED)
find_package(tomlplusplus REQUIRED)
find_package(nlohmann_json REQUIRED)
find_package(Threads REQUIRED)

# The parameter store (TOML, atomic save), for ldm-node, ldmd and their tests; and the simulated
# board (ldm/node/sim_board.hpp, header-only), for ldm-node and the latency benchmark.
add_library(ldm_node_params STATIC src/param_file.cpp)
target_include_directories(ldm_node_params PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(ldm_node_params PUBLIC ldm_firmware ldm_runtime ldm_hal_fake ldm_plant PRIVATE tomlplusplus::tomlplusplus)

# The robust profile's planner (Move profile 5) for the CAN node of ldm-node and ldmd: host/robust's
# LP on a worker thread (ldm/node/robust_planner.hpp).
add_library(ldm_node_robust STATIC src/robust_planner.cpp)
target_include_directories(ldm_node_robust PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(ldm_node_robust PUBLIC ldm_firmware ldm_robust Threads::Threads)

add_executable(ldm-node src/main.cpp src/options.cpp)
target_link_libraries(ldm-node PRIVATE ldm_node_params ldm_node_robust ldm_runtime ldm_plant_file ldm_sim ldm_hal_linux ldm_host_text CLI11::CLI11
                      nlohmann_json::nlohmann_json Threads::Threads)
target_compile_definitions(ldm-node PRIVATE LDM_VERSION="${PROJECT_VERSION}")
