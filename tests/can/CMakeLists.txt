# CAN tests on the kernel's real CAN stack: this machine's kernel has none, so each test runs its
# command inside user-mode Linux with virtual CAN buses (uml-run.sh; the packages come from
# scripts/setup-debian.sh). No root needed; a test fails, never skips, when UML cannot run.
# ctest's TIMEOUT stays above uml-run.sh's own (--timeout), which kills the UML and says why.
set(LDM_UML_RUN ${CMAKE_CURRENT_SOURCE_DIR}/uml-run.sh)

# The stack itself: cansend / candump (data and remote frames) and a python-can round trip on
# vcan0; prints the figure uml_boot_to_command_ms.
add_test(NAME can_kernel_stack
         COMMAND ${LDM_UML_RUN} --vcan 1 --timeout 120 --
                 ${CMAKE_CURRENT_SOURCE_DIR}/test_kernel_stack.sh)
set_tests_properties(can_kernel_stack PROPERTIES TIMEOUT 150 LABELS can)

# ldm-node on vcan0: a Move to 5 mm (--state-out), heartbeats, SaveParams, refusals and the kernel
# filters, error passive and bus-off, --duration-s, the interface deleted.
add_test(NAME can_node_vcan
         COMMAND ${LDM_UML_RUN} --vcan 1 --timeout 150 --
                 ${CMAKE_CURRENT_SOURCE_DIR}/test_node_vcan.sh $<TARGET_FILE:ldm-node>)
set_tests_properties(can_node_vcan PROPERTIES TIMEOUT 180 LABELS can)

# A third party's decoder of a bus log: docs/can/ldm.dbc read by the independent DBC reader
# (tests/common/dbc_reader.hpp, none of the firmware's codec), every frame of a candump -L log
# decoded; fails on an id not in the DBC (node-adjusted), a wrong length, a signal out of range.
add_executable(ldm-dbc-decode-check dbc_decode_check.cpp)
target_include_directories(ldm-dbc-decode-check PRIVATE ${PROJECT_SOURCE_DIR}/tests/common)

# ldmctl against an ldm-node on vcan0: move --wait, a retarget mid-move, stop mid-profile, stages
# --wait, estop / faulted / clear, get / set / save and the reload after a restart, the heartbeat
# and status periods through monitor --json; every --json line parses.
add_test(NAME can_ctl_vcan
         COMMAND ${LDM_UML_RUN} --vcan 1 --timeout 150 --
                 ${CMAKE_CURRENT_SOURCE_DIR}/test_ctl_vcan.sh $<TARGET_FILE:ldm-node> $<TARGET_FILE:ldmctl>)
set_tests_properties(can_ctl_vcan PROPERTIES TIMEOUT 180 LABELS can)

# Third-party tools: cansend frames from docs/can/protocol.md's layout, a python-can client
# written from the document alone (python_client.py), the bus log decoded by the DBC.
add_test(NAME can_thirdparty_vcan
         COMMAND ${LDM_UML_RUN} --vcan 1 --timeout 120 --
                 ${CMAKE_CURRENT_SOURCE_DIR}/test_thirdparty_vcan.sh $<TARGET_FILE:ldm-node>
                 $<TARGET_FILE:ldm-dbc-decode-check>)
set_tests_properties(can_thirdparty_vcan PROPERTIES TIMEOUT 150 LABELS can)

# Sixteen ldm-node processes on one vcan0, commanded together: every plant on target, no frame
# lost (each node's counts against the bus log, heartbeat seq continuity), the bus load.
add_test(NAME can_bus16_vcan
         COMMAND ${LDM_UML_RUN} --vcan 1 --timeout 140 --
                 ${CMAKE_CURRENT_SOURCE_DIR}/test_bus16_vcan.sh $<TARGET_FILE:ldm-node> $<TARGET_FILE:ldmctl>)
set_tests_properties(can_bus16_vcan PROPERTIES TIMEOUT 170 LABELS can)

# The command watchdog set by ldmctl: the fault within the timeout + a tick + the heartbeat period
# of the host's last frame (candump -L timestamps).
add_test(NAME can_watchdog_vcan
         COMMAND ${LDM_UML_RUN} --vcan 1 --timeout 120 --
                 ${CMAKE_CURRENT_SOURCE_DIR}/test_watchdog_vcan.sh $<TARGET_FILE:ldm-node> $<TARGET_FILE:ldmctl>)
set_tests_properties(can_watchdog_vcan PROPERTIES TIMEOUT 150 LABELS can)

# Bus-off (an injected error frame) and the interface deleted, as ldmctl (monitor, stages --wait,
# status) reports them, and the node's fault bus_off through ldmctl.
add_test(NAME can_busoff_vcan
         COMMAND ${LDM_UML_RUN} --vcan 1 --timeout 120 --
                 ${CMAKE_CURRENT_SOURCE_DIR}/test_busoff_vcan.sh $<TARGET_FILE:ldm-node> $<TARGET_FILE:ldmctl>)
set_tests_properties(can_busoff_vcan PROPERTIES TIMEOUT 150 LABELS can)
