# HAL capability concepts and the host fake backend.
add_library(ldm_hal INTERFACE)
target_include_directories(ldm_hal INTERFACE ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(ldm_hal INTERFACE ldm_units)  # the concepts speak in units, nothing above

add_library(ldm_hal_fake INTERFACE)
target_include_directories(ldm_hal_fake INTERFACE ${CMAKE_CURRENT_SOURCE_DIR}/fake/include)
target_link_libraries(ldm_hal_fake INTERFACE ldm_hal)

if(CMAKE_CROSSCOMPILING)
  # STM32 register-level backends (F1, F2, F4) and Cortex-M helpers: bare-metal builds only.
  add_library(ldm_hal_stm32 INTERFACE)
  target_include_directories(ldm_hal_stm32 INTERFACE ${CMAKE_CURRENT_SOURCE_DIR}/stm32/include)
  target_link_libraries(ldm_hal_stm32 INTERFACE ldm_hal)

  add_library(ldm_hal_cortexm INTERFACE)
  target_include_directories(ldm_hal_cortexm INTERFACE ${CMAKE_CURRENT_SOURCE_DIR}/cortexm/include)
endif()

if(NOT CMAKE_CROSSCOMPILING)
  # SocketCAN (Linux): a raw CAN socket as a hal::CanPort. Its header has no Linux header in it.
  add_library(ldm_hal_linux STATIC linux/src/socketcan.cpp)
  target_include_directories(ldm_hal_linux PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/linux/include)
  target_link_libraries(ldm_hal_linux PUBLIC ldm_hal)
endif()

if(NOT CMAKE_CROSSCOMPILING)
  # An SLCAN adapter on a serial line (or a pty) as a hal::CanPort; its lines are
  # ldm/hal/slcan.hpp, shared with the boards' serial-line CAN.
  target_sources(ldm_hal_linux PRIVATE linux/src/slcan_serial.cpp)
endif()
