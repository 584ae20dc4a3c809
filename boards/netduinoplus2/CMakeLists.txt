# Netduino Plus 2 (STM32F405RG, Cortex-M4F), which QEMU runs as -M netduinoplus2: board library.
ldm_add_board(netduinoplus2
  CPU_FLAGS -mcpu=cortex-m4 -mthumb -mfloat-abi=hard -mfpu=fpv4-sp-d16
  SOURCES board.cpp clock.cpp startup.cpp
  LINKER_SCRIPT linker.ld
  QEMU_MACHINE netduinoplus2)
