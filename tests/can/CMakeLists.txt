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
