# Header-only, integer-only firmware core shared bit for bit by every target.
add_library(ldm_firmware INTERFACE)
target_include_directories(ldm_firmware INTERFACE ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(ldm_firmware INTERFACE ldm_hal)
