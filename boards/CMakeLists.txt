# Board ports (cross builds only): the board chosen by the preset (LDM_BOARD) declares its
# ldm_board_<board> library for images, and any board-only images.
add_subdirectory(${LDM_BOARD})
