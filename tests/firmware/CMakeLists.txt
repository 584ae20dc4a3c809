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

# What two contexts share (mailboxes, rings, the fault latch, the application's tick and
# planning): stress tests on real threads, also built under ThreadSanitizer (the tsan preset).
ldm_add_test(test_concurrency
  SOURCES test_concurrency.cpp
  LIBS ldm_firmware ldm_hal_fake)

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
