# The firmware core, header-only and integer-only, shared bit for bit by every target.
# ldm_units is the leaf both the core and the HAL build on: strong units (ticks, duty,
# positions), fixed-point helpers and the error-value type. It includes nothing else of ours.
add_library(ldm_units INTERFACE)
target_include_directories(ldm_units INTERFACE ${CMAKE_CURRENT_SOURCE_DIR}/units/include)

# The core: model, planner, profile and playback, scheduler, estimator, application.
add_library(ldm_firmware INTERFACE)
target_include_directories(ldm_firmware INTERFACE ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(ldm_firmware INTERFACE ldm_units ldm_hal)
