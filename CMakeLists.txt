cmake_minimum_required(VERSION 3.25)
project(ldm VERSION 0.1.0 LANGUAGES CXX)

# Sensorless linear DC motor positioning: header-only fixed-point firmware core, HAL backends,
# host plant model and tools. See README.md.

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
set(CMAKE_RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bin)

option(LDM_BUILD_TESTS "Build the unit and integration tests" ON)
option(LDM_BUILD_BENCH "Build the Google Benchmark programs" ON)
option(LDM_SANITIZE "Build with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)
option(LDM_SANITIZE_THREAD "Build with ThreadSanitizer (only the tests of what two contexts share)" OFF)
option(LDM_WERROR "Treat compiler warnings as errors (CI does)" OFF)

add_compile_options(-Wall -Wextra -Wpedantic -Wconversion -Wshadow)
if(LDM_WERROR)
  add_compile_options(-Werror)
endif()
if(LDM_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-sanitize-recover=all -fno-omit-frame-pointer)
  add_link_options(-fsanitize=address,undefined)
endif()
if(LDM_SANITIZE_THREAD)
  add_compile_options(-fsanitize=thread -fno-omit-frame-pointer)
  add_link_options(-fsanitize=thread)
endif()

if(CMAKE_CROSSCOMPILING)
  # Bare-metal images for one board (cmake --preset <board>): the core, the STM32 backends, the
  # board and the QEMU tests. host/ and the GoogleTest suites need host libraries.
  set(LDM_BOARD "" CACHE STRING "Board to build images for (a folder under boards/)")
  if(NOT LDM_BOARD OR NOT EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/boards/${LDM_BOARD}/CMakeLists.txt)
    message(FATAL_ERROR "LDM_BOARD='${LDM_BOARD}': use a board preset (cmake --preset bluepill-f103, "
                        "netduino2 or netduinoplus2)")
  endif()
  include(cmake/firmware_image.cmake)
  add_subdirectory(firmware)
  add_subdirectory(hal)
  add_subdirectory(boards)
  enable_testing()
  add_subdirectory(tests/qemu)
  return()
endif()

add_subdirectory(firmware)
add_subdirectory(hal)
add_subdirectory(host)
if(LDM_SANITIZE)
  # The numerical libraries the slowest tests spend their time in (the plant's integrator, the
  # simulator's loop, the identification's fits, the robust planner's searches) at -O1, as
  # AddressSanitizer's documentation advises for speed: about ten times faster than -O0, the same
  # checks. The tests themselves stay at -O0 (quicker to build, and nothing inlined away).
  foreach(lib ldm_plant ldm_sim ldm_identify ldm_robust ldm_analysis ldm_shaping)
    target_compile_options(${lib} PRIVATE -O1)
  endforeach()
endif()
if(LDM_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
if(LDM_BUILD_BENCH)
  add_subdirectory(bench)
endif()
