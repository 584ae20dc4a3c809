# Header-only helpers the host programs share (command-line text).
add_library(ldm_host_text INTERFACE)
target_include_directories(ldm_host_text INTERFACE ${CMAKE_CURRENT_SOURCE_DIR}/include)
