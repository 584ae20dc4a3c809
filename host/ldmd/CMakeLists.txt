# ldmd: the driver daemon for a Linux single-board computer (GPIO and PWM through hal/linux,
# commands over SocketCAN and a Unix socket).
find_package(CLI11 CONFIG REQUIRED)
find_package(tomlplusplus REQUIRED)

add_library(ldmd_config STATIC src/config.cpp)
target_include_directories(ldmd_config PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/src)
target_link_libraries(ldmd_config PUBLIC ldm_firmware PRIVATE ldm_sim tomlplusplus::tomlplusplus)

# The board (bridge, App, node) and its tick, shared with the concurrency test.
add_library(ldmd_board INTERFACE)
target_include_directories(ldmd_board INTERFACE ${CMAKE_CURRENT_SOURCE_DIR}/src)
target_link_libraries(ldmd_board INTERFACE ldm_firmware ldm_node_params ldm_node_robust ldm_runtime ldm_hal_linux)

add_executable(ldmd src/main.cpp)
target_link_libraries(ldmd PRIVATE ldmd_board ldmd_config ldm_plant_file ldm_sim CLI11::CLI11)
target_compile_definitions(ldmd PRIVATE LDM_VERSION="${PROJECT_VERSION}")
