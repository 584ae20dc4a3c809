# Board ports (cross builds only): the board chosen by the preset (LDM_BOARD) declares its
# ldm_board_<board> library for images, and any board-only images.
add_subdirectory(${LDM_BOARD})

# The firmware application for the board (boards/common/app_main.cpp); the bluepill's images are
# held to the budgets: flash <= 16 KiB, static RAM (data + bss) <= 4 KiB. The application images
# (ldm-app-*) carry the CAN node, SLCAN and the USART besides (the protocol's table stays out of
# them, see can_protocol.hpp), or the node and bxCAN (ldm-app-can-*): flash <= 24 KiB for them, of
# the part's 64 (their sizes and headroom: boards/bluepill-f103/README.md).
if(LDM_BOARD STREQUAL "bluepill-f103")
  set(budget MAX_FLASH 16384 MAX_RAM 4096)
  set(app_budget MAX_FLASH 24576 MAX_RAM 4096)
endif()
ldm_add_image(ldm-app-${LDM_BOARD} BOARD ${LDM_BOARD} SOURCES common/app_main.cpp ${app_budget})
# The same application playing a built-in demo sequence (a bench check without a host).
ldm_add_image(ldm-demo-${LDM_BOARD} BOARD ${LDM_BOARD} SOURCES common/app_main.cpp ${budget})
target_compile_definitions(ldm-demo-${LDM_BOARD} PRIVATE LDM_DEMO_SEQUENCE=1)
# The bluepill's other bridge style, IN1/IN2 drivers (boards/bluepill-f103/README.md).
if(LDM_BOARD STREQUAL "bluepill-f103")
  ldm_add_image(ldm-app-bluepill-f103-in1in2 BOARD bluepill-f103-in1in2 SOURCES common/app_main.cpp ${app_budget})
endif()
# The application taking its commands on the CAN bus instead (bxCAN, common/can_line.hpp; one
# transport per image, the node's one receive context), held to the same budget; on the
# bluepill for both bridge styles (CAN on PA11 / PA12 clashes with neither).
ldm_add_image(ldm-app-can-${LDM_BOARD} BOARD ${LDM_BOARD} SOURCES common/app_main.cpp ${app_budget})
target_compile_definitions(ldm-app-can-${LDM_BOARD} PRIVATE LDM_TRANSPORT_CAN=1)
if(LDM_BOARD STREQUAL "bluepill-f103")
  ldm_add_image(ldm-app-can-bluepill-f103-in1in2 BOARD bluepill-f103-in1in2 SOURCES common/app_main.cpp ${app_budget})
  target_compile_definitions(ldm-app-can-bluepill-f103-in1in2 PRIVATE LDM_TRANSPORT_CAN=1)
endif()
