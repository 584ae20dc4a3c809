ldm_add_test(test_analysis SOURCES test_metrics.cpp test_reference.cpp test_fit.cpp LIBS ldm_analysis)
ldm_add_test(test_plant SOURCES test_plant_ideal.cpp test_plant_full.cpp LIBS ldm_plant)
ldm_add_test(test_robust SOURCES test_robust.cpp LIBS ldm_robust ldm_analysis ldm_plant)

# ldm-node without kernel CAN: its command line and exit statuses (the built binary), and its
# parameter store, alone and behind the CAN node. On a real vcan: tests/can/test_node_vcan.sh.
ldm_add_test(test_ldm_node SOURCES test_ldm_node.cpp ${PROJECT_SOURCE_DIR}/tests/sim/sim_cli.cpp
  LIBS ldm_node_params ldm_hal_fake)
target_include_directories(test_ldm_node PRIVATE ${PROJECT_SOURCE_DIR}/tests/sim)
target_compile_definitions(test_ldm_node PRIVATE LDM_SIM_EXE="$<TARGET_FILE:ldm-node>")
add_dependencies(test_ldm_node ldm-node)

# ldmctl end to end over SLCAN on a pseudo-terminal: a fake adapter and node (can::Node, the App,
# the exact plant) on the master side, the real ldmctl run by the CLI tests' runner on the slave
# side; and the SlcanSerial port itself.
find_package(nlohmann_json REQUIRED)
ldm_add_test(test_ldmctl
  SOURCES test_ldmctl.cpp ${PROJECT_SOURCE_DIR}/tests/sim/sim_cli.cpp
  LIBS ldm_firmware ldm_hal_fake ldm_hal_linux ldm_plant nlohmann_json::nlohmann_json)
target_include_directories(test_ldmctl PRIVATE ${PROJECT_SOURCE_DIR}/tests/sim)
target_compile_definitions(test_ldmctl PRIVATE LDM_SIM_EXE="$<TARGET_FILE:ldmctl>")
add_dependencies(test_ldmctl ldmctl)

# The Linux runtime (Unix frame socket, tick loop, latency histogram) and ldmd's configuration
# reader, on the documented example, the board configs and bad files.
ldm_add_test(test_runtime SOURCES test_runtime.cpp ${PROJECT_SOURCE_DIR}/tests/sim/sim_cli.cpp
  LIBS ldm_runtime ldmd_config)
target_include_directories(test_runtime PRIVATE ${PROJECT_SOURCE_DIR}/tests/sim)
target_compile_definitions(test_runtime PRIVATE LDM_SIM_EXE="$<TARGET_FILE:ldmd>" LDM_SOURCE_DIR="${PROJECT_SOURCE_DIR}")

# ldmd and the Unix frame socket on this host (no GPIO here: the gpiochip tests run in QEMU,
# tests/gpio): ldmctl --socket against ldm-node, ldmd on a PWM sysfs-shaped tree, its errors.
add_test(NAME ldmd_host COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/test_ldmd_host.sh $<TARGET_FILE:ldmd>
                                $<TARGET_FILE:ldmctl> $<TARGET_FILE:ldm-node>)
set_tests_properties(ldmd_host PROPERTIES TIMEOUT 120)

# ldmctl calibrate end to end without a kernel: ldmctl --socket against ldm-node --socket, the
# recording's CSV against the plant replayed from it, the refusals, the identification and its upload.
ldm_add_test(test_calibrate_socket SOURCES test_calibrate_socket.cpp
  LIBS ldm_plant ldm_sim nlohmann_json::nlohmann_json)
target_compile_definitions(test_calibrate_socket PRIVATE LDM_NODE_EXE="$<TARGET_FILE:ldm-node>"
  LDMCTL_EXE="$<TARGET_FILE:ldmctl>")
add_dependencies(test_calibrate_socket ldm-node ldmctl)

# ldm-node --curve end to end without a kernel: ldmctl --socket moves against ldm-node --socket on
# a bent plant, with the plant's measured static curve and without.
ldm_add_test(test_node_curve SOURCES test_node_curve.cpp
  LIBS ldm_plant ldm_sim nlohmann_json::nlohmann_json)
target_compile_definitions(test_node_curve PRIVATE LDM_NODE_EXE="$<TARGET_FILE:ldm-node>"
  LDMCTL_EXE="$<TARGET_FILE:ldmctl>")
add_dependencies(test_node_curve ldm-node ldmctl)

# The robust profile end to end without a kernel: ldmctl --socket against ldm-node --socket.
add_test(NAME robust_socket COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/test_robust_socket.sh $<TARGET_FILE:ldmctl>
                                    $<TARGET_FILE:ldm-node>)
set_tests_properties(robust_socket PROPERTIES TIMEOUT 300)

# ldmd's tick thread and main thread on its board at once (also under ThreadSanitizer: tests/).
ldm_add_test(test_daemon_concurrency SOURCES test_daemon_concurrency.cpp LIBS ldmd_board ldm_hal_fake ldm_sim)

# The robust profile's host planner (ldm/node/robust_planner.hpp): its conversions, the worker's
# hand-over, and the node on real threads while a plan is computed (also under ThreadSanitizer:
# tests/).
ldm_add_test(test_robust_planner SOURCES test_robust_planner.cpp
  LIBS ldm_node_robust ldm_node_params ldm_hal_fake ldm_plant ldm_sim ldm_runtime)
