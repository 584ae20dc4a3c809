# Netduino 2 (STM32F205RF, Cortex-M3), which QEMU runs as -M netduino2: board library.
ldm_add_board(netduino2
  CPU_FLAGS -mcpu=cortex-m3 -mthumb -mfloat-abi=soft
  SOURCES board.cpp clock.cpp startup.cpp
  LINKER_SCRIPT linker.ld
  QEMU_MACHINE netduino2)
