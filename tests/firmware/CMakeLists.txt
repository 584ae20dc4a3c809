# Firmware core tests: fixed point, model, planner, estimator, scheduler; plus a build-time
# check that the core compiles freestanding with no floating-point registers at all.
ldm_add_test(test_firmware
  SOURCES test_fixed.cpp test_model.cpp test_scheduler.cpp test_estimator.cpp
  LIBS ldm_firmware ldm_hal_fake)

ldm_add_test(test_planner
  SOURCES test_planner.cpp
  LIBS ldm_firmware ldm_hal_fake ldm_plant ldm_analysis)

# The planner's stages, each on its own, against the exact host plant and the continuous optimum.
ldm_add_test(test_planner_stages
  SOURCES test_planner_stages.cpp
  LIBS ldm_firmware ldm_plant ldm_analysis)

# The randomized planner sweep (fixed seeds, bounded count) on the exact host plant.
ldm_add_test(test_sweep
  SOURCES test_sweep.cpp
  LIBS ldm_firmware ldm_plant ldm_analysis)

# The application against the exact host plant: commands, plans, faults, refusals.
ldm_add_test(test_app
  SOURCES test_app.cpp
  LIBS ldm_firmware ldm_hal_fake ldm_plant)

# The static duty-to-position curve: the table's arithmetic, its refusals, the chord plan, and the
# App, estimator and prediction with it.
ldm_add_test(test_curve
  SOURCES test_curve.cpp
  LIBS ldm_firmware ldm_hal_fake ldm_plant)

# What two contexts share (mailboxes, rings, the fault latch, the application's tick and
# planning, the calibration recorder and the CAN node's recording): stress tests on real threads,
# also built under ThreadSanitizer (the tsan preset). test_recorder.cpp has the recorder's unit
# tests too.
ldm_add_test(test_concurrency
  SOURCES test_concurrency.cpp test_recorder.cpp
  LIBS ldm_firmware ldm_hal_fake)
# The same, every thread on one processor: a wait that spins without yielding hangs there (it
# did on CI, where two of these ran beside each other's threads on two cores).
add_test(NAME concurrency_one_core
  COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/one_core.sh $<TARGET_FILE:test_concurrency>)
set_tests_properties(concurrency_one_core PROPERTIES TIMEOUT 300)

# Integer-only guarantee: -mgeneral-regs-only makes any use of float or double a compile error.
add_library(firmware_freestanding_check OBJECT freestanding_check.cpp)
target_link_libraries(firmware_freestanding_check PRIVATE ldm_firmware)
target_compile_options(firmware_freestanding_check PRIVATE
  -ffreestanding -fno-exceptions -fno-rtti $<$<STREQUAL:${CMAKE_SYSTEM_PROCESSOR},x86_64>:-mgeneral-regs-only>)
add_dependencies(test_firmware firmware_freestanding_check)

# The host half of the trace comparison: the fixed sequence through the fake bridge.
add_executable(ldm-trace-host trace_host.cpp)
target_include_directories(ldm-trace-host PRIVATE ${PROJECT_SOURCE_DIR}/tests/common ${PROJECT_SOURCE_DIR}/boards/common)
target_link_libraries(ldm-trace-host PRIVATE ldm_firmware ldm_hal_fake)

# The CAN node in front of the application, against the exact host plant: every command, its
# answer, every refusal's Error frame, the periods, the watchdog, bus-off.
ldm_add_test(test_can_node
  SOURCES test_can_node.cpp
  LIBS ldm_firmware ldm_hal_fake ldm_plant)

# The CAN protocol's table, codec and DBC: consistency, round trips, bit-exact frames, the
# committed docs/can/ldm.dbc against the generator and read back by an independent reader, and
# docs/can/protocol.md's tables and examples (played to a node with the boards' calibration).
ldm_add_test(test_can_codec SOURCES test_can_codec.cpp LIBS ldm_firmware ldm_hal_fake ldm_can_host)
target_include_directories(test_can_codec PRIVATE ${PROJECT_SOURCE_DIR}/tests/common ${PROJECT_SOURCE_DIR}/boards/common)
target_compile_definitions(test_can_codec PRIVATE LDM_SOURCE_DIR="${PROJECT_SOURCE_DIR}" LDM_CAN_DBC_EXE="$<TARGET_FILE:ldm-can-dbc>")
add_dependencies(test_can_codec ldm-can-dbc)

# SLCAN (slcan.hpp): frames through the encoder and the parser, malformed lines, the adapter's
# answers. The same source is compiled again freestanding with no floating-point registers (its
# LDM_SLCAN_FREESTANDING_CHECK block): the header runs on a board's USART.
ldm_add_test(test_slcan SOURCES test_slcan.cpp LIBS ldm_firmware)
add_library(slcan_freestanding_check OBJECT test_slcan.cpp)
target_compile_definitions(slcan_freestanding_check PRIVATE LDM_SLCAN_FREESTANDING_CHECK)
target_link_libraries(slcan_freestanding_check PRIVATE ldm_firmware)
target_compile_options(slcan_freestanding_check PRIVATE
  -ffreestanding -fno-exceptions -fno-rtti $<$<STREQUAL:${CMAKE_SYSTEM_PROCESSOR},x86_64>:-mgeneral-regs-only>)
add_dependencies(test_slcan slcan_freestanding_check)

# The host half of the SLCAN session under QEMU (tests/qemu/slcan_session.cpp): drives the
# session image over its serial line, then replays the frames it received through the fake
# bridge. The board presets' ctest runs it (tests/qemu/CMakeLists.txt).
add_executable(ldm-slcan-session ${PROJECT_SOURCE_DIR}/tests/qemu/slcan_session.cpp)
target_include_directories(ldm-slcan-session PRIVATE ${PROJECT_SOURCE_DIR}/tests/common ${PROJECT_SOURCE_DIR}/boards/common)
target_link_libraries(ldm-slcan-session PRIVATE ldm_firmware ldm_hal_fake)

# The serial line in front of the node (boards/common/serial_node.hpp) over a fake USART.
ldm_add_test(test_serial_node SOURCES test_serial_node.cpp LIBS ldm_firmware ldm_hal_fake)
target_include_directories(test_serial_node PRIVATE ${PROJECT_SOURCE_DIR}/boards/common)
