# Images ctest runs under QEMU (netduino2, netduinoplus2): the STM32 bridge backends driven
# through the HBridge API with their timer registers read back, and the TIM2 instruction counter.
# Pass or fail is the exit status (semihosting SYS_EXIT_EXTENDED); the output is for people.
get_target_property(qemu_machine ldm_board_${LDM_BOARD} LDM_QEMU_MACHINE)
if(NOT qemu_machine)
  return()  # QEMU cannot run this board (bluepill: no TIM1, GPIO or RCC model); images only
endif()

foreach(test_name registers cycle_counter)
  ldm_add_image(test_${test_name} BOARD ${LDM_BOARD} SOURCES test_${test_name}.cpp)
  add_test(NAME ${LDM_BOARD}.${test_name} COMMAND test_${test_name})
  set_tests_properties(${LDM_BOARD}.${test_name} PROPERTIES TIMEOUT 30 LABELS qemu)
endforeach()
