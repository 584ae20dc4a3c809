# Board ports (cross builds only): the board chosen by the preset (LDM_BOARD) declares its
# ldm_board_<board> library for images, and any board-only images.
add_subdirectory(${LDM_BOARD})

# The firmware application for the board (boards/common/app_main.cpp); the bluepill's is held
# to the budgets: flash <= 16 KiB, static RAM (data + bss) <= 4 KiB.
if(LDM_BOARD STREQUAL "bluepill-f103")
  ldm_add_image(ldm-app-${LDM_BOARD} BOARD ${LDM_BOARD} SOURCES common/app_main.cpp
    MAX_FLASH 16384 MAX_RAM 4096)
else()
  ldm_add_image(ldm-app-${LDM_BOARD} BOARD ${LDM_BOARD} SOURCES common/app_main.cpp)
endif()
