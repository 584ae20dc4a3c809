# Blue Pill (STM32F103C8, Cortex-M3): board libraries for both bridge styles (PWM + DIR, the
# default, and IN1/IN2), and the idle image with the budgets the application must meet
# (flash <= 16 KiB, static RAM <= 4 KiB).
ldm_add_board(bluepill-f103
  CPU_FLAGS -mcpu=cortex-m3 -mthumb -mfloat-abi=soft
  SOURCES board.cpp clock.cpp startup.cpp
  LINKER_SCRIPT linker.ld)
ldm_add_board(bluepill-f103-in1in2
  CPU_FLAGS -mcpu=cortex-m3 -mthumb -mfloat-abi=soft
  SOURCES board.cpp clock.cpp startup.cpp
  LINKER_SCRIPT linker.ld
  DEFINITIONS LDM_BLUEPILL_IN1IN2=1)

ldm_add_image(ldm-bluepill-f103-idle BOARD bluepill-f103 SOURCES idle_main.cpp
  MAX_FLASH 16384 MAX_RAM 4096)
