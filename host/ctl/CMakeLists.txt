# ldmctl: the command-line client of the CAN protocol, over SocketCAN, an SLCAN adapter or a daemon's Unix socket.
find_package(CLI11 CONFIG REQUIRED)
find_package(nlohmann_json REQUIRED)

add_executable(ldmctl
  src/main.cpp
  src/options.cpp
  src/decode.cpp
  src/bus.cpp
  src/commands.cpp
  src/calibrate.cpp)
# ldm_identify: calibrate's identification of omega and zeta from the recorded coil current;
# ldm_sim: curve's table syntax and its rounding (sim::parse_curve, sim::curve_for).
target_link_libraries(ldmctl PRIVATE ldm_firmware ldm_hal_linux ldm_runtime ldm_host_text ldm_identify ldm_sim CLI11::CLI11
                      nlohmann_json::nlohmann_json)
target_compile_definitions(ldmctl PRIVATE LDM_VERSION="${PROJECT_VERSION}")
