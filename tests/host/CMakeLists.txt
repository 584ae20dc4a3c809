ldm_add_test(test_analysis SOURCES test_metrics.cpp test_reference.cpp test_fit.cpp LIBS ldm_analysis)
ldm_add_test(test_plant SOURCES test_plant_ideal.cpp test_plant_full.cpp LIBS ldm_plant)

# ldm-node without kernel CAN: its command line and exit statuses (the built binary), and its
# parameter store, alone and behind the CAN node. On a real vcan: tests/can/test_node_vcan.sh.
ldm_add_test(test_ldm_node SOURCES test_ldm_node.cpp LIBS ldm_node_params ldm_hal_fake)
target_compile_definitions(test_ldm_node PRIVATE LDM_NODE_EXE="$<TARGET_FILE:ldm-node>")
add_dependencies(test_ldm_node ldm-node)
