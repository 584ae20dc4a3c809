# The host side of the CAN protocol: the DBC generated from the protocol's table (ldm_can_host)
# and ldm-can-dbc, which writes docs/can/ldm.dbc (and checks it: --check).
find_package(CLI11 CONFIG REQUIRED)

add_library(ldm_can_host STATIC src/dbc.cpp)
target_include_directories(ldm_can_host PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(ldm_can_host PUBLIC ldm_firmware)

add_executable(ldm-can-dbc src/dbc_main.cpp)
target_link_libraries(ldm-can-dbc PRIVATE ldm_can_host CLI11::CLI11)
