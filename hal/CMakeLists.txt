# HAL capability concepts and the host fake backend.
add_library(ldm_hal INTERFACE)
target_include_directories(ldm_hal INTERFACE ${CMAKE_CURRENT_SOURCE_DIR}/include)

add_library(ldm_hal_fake INTERFACE)
target_include_directories(ldm_hal_fake INTERFACE ${CMAKE_CURRENT_SOURCE_DIR}/fake/include)
target_link_libraries(ldm_hal_fake INTERFACE ldm_hal)
