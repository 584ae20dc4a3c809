# Bare-metal images for the boards: ldm_add_board() declares a board (CPU flags, linker script,
# startup and clock sources), ldm_add_image() links an image for one. Run with `cmake -P`, this
# same file is the post-build check (heap and soft-float symbols, size budgets).
#
#   ldm_add_board(<board> CPU_FLAGS <flags...> SOURCES <files...> LINKER_SCRIPT <file>
#                 [QEMU_MACHINE <machine>] [DEFINITIONS <defs...>])
#   ldm_add_image(<name> BOARD <board> SOURCES <files...> [LIBS <targets...>]
#                 [MAX_FLASH <bytes>] [MAX_RAM <bytes>])
# produce target <name> (file <name>.elf), <name>.bin and <name>.map next to it; after linking
# they print arm-none-eabi-size and fail the build (deleting .elf and .bin) if the image holds
# malloc/free/_sbrk, operator new, any __aeabi_f*/__aeabi_d* (software floating point), or
# exceeds MAX_FLASH (text + data) or MAX_RAM (data + bss). Sizes are printed as figures, one line
# each: `figure <image>_flash N bytes (limit L)` and `figure <image>_ram N bytes (limit L)`, L the
# budget or `none`. DEFINITIONS are compile definitions of the board's objects and of every image
# built on it (one board folder can so give several boards, e.g. two bridge styles).

if(CMAKE_SCRIPT_MODE_FILE)
  # --- Post-build check: cmake -DELF= -DNM= -DSIZE= [-DMAX_FLASH=] [-DMAX_RAM=] -P this file ---
  get_filename_component(image "${ELF}" NAME)
  execute_process(COMMAND "${SIZE}" "${ELF}" RESULT_VARIABLE rc)
  execute_process(COMMAND "${SIZE}" -B "${ELF}" OUTPUT_VARIABLE size_out RESULT_VARIABLE rc2)
  execute_process(COMMAND "${NM}" "${ELF}" OUTPUT_VARIABLE nm_out RESULT_VARIABLE rc3)
  if(NOT rc EQUAL 0 OR NOT rc2 EQUAL 0 OR NOT rc3 EQUAL 0)
    file(REMOVE "${ELF}")
    message(FATAL_ERROR "${image}: arm-none-eabi-size or arm-none-eabi-nm failed")
  endif()

  set(problems "")
  string(REPLACE "\n" ";" nm_lines "${nm_out}")
  foreach(line IN LISTS nm_lines)
    string(REGEX REPLACE "^.* " "" symbol "${line}")
    if(symbol MATCHES "^_?(malloc|free|calloc|realloc)(_r)?$" OR symbol MATCHES "^_sbrk(_r)?$")
      list(APPEND problems "heap: ${symbol}")
    elseif(symbol MATCHES "^_Zn[wa][jm]")  # operator new, new[]
      list(APPEND problems "heap (operator new): ${symbol}")
    elseif(symbol MATCHES "^__aeabi_[fd]")
      list(APPEND problems "software floating point: ${symbol}")
    endif()
  endforeach()

  # Berkeley format: text data bss dec hex filename.
  string(REGEX MATCH "\n *([0-9]+)[ \t]+([0-9]+)[ \t]+([0-9]+)" _ "${size_out}")
  math(EXPR flash "${CMAKE_MATCH_1} + ${CMAKE_MATCH_2}")
  math(EXPR ram "${CMAKE_MATCH_2} + ${CMAKE_MATCH_3}")
  set(budget "${image}: flash ${flash} bytes (text + data), static RAM ${ram} bytes (data + bss)")
  if(MAX_FLASH)
    string(APPEND budget ", flash budget ${MAX_FLASH}")
    if(flash GREATER MAX_FLASH)
      list(APPEND problems "flash ${flash} > budget ${MAX_FLASH}")
    endif()
  endif()
  if(MAX_RAM)
    string(APPEND budget ", RAM budget ${MAX_RAM}")
    if(ram GREATER MAX_RAM)
      list(APPEND problems "static RAM ${ram} > budget ${MAX_RAM}")
    endif()
  endif()
  message("${budget}")
  string(REGEX REPLACE "\\.elf$" "" figure_name "${image}")
  foreach(what flash ram)
    string(TOUPPER "MAX_${what}" limit_var)
    set(limit "${${limit_var}}")
    if(NOT limit)
      set(limit none)
    endif()
    message("figure ${figure_name}_${what} ${${what}} bytes (limit ${limit})")
  endforeach()
  if(problems)
    string(REGEX REPLACE "\\.elf$" ".bin" bin "${ELF}")
    file(REMOVE "${ELF}" "${bin}")
    list(JOIN problems "\n  " text)
    message(FATAL_ERROR "${image} rejected (image deleted):\n  ${text}")
  endif()
  return()
endif()

set(LDM_FIRMWARE_IMAGE_SCRIPT ${CMAKE_CURRENT_LIST_FILE})
get_filename_component(LDM_BOARDS_COMMON_DIR ${CMAKE_CURRENT_LIST_DIR}/../boards/common ABSOLUTE)

# Flags for everything that runs on the MCU. -Os: the bluepill's 16 KiB budget matters more
# than speed, and the instruction budgets are measured on the same code that ships.
# Link-time optimisation: the core is header-only, but the board's objects (clocks, wiring,
# handlers) and each image's main meet only at the link; across them LTO saves about 500 bytes
# of the bluepill's 16 KiB and a few instructions of the tick (what the budgets count).
set(LDM_FIRMWARE_COMPILE_OPTIONS
  -Os -g -flto
  -ffunction-sections -fdata-sections
  -fno-exceptions -fno-rtti -fno-threadsafe-statics
  -fno-common)
set(LDM_FIRMWARE_LINK_OPTIONS
  -Os -flto
  -nostartfiles --specs=nano.specs --specs=nosys.specs
  -Wl,--gc-sections -Wl,--no-warn-rwx-segments)

# ctest's emulator for QEMU boards: fails with a clear message when qemu-system-arm is missing,
# else runs the image with semihosting (console and exit status) and, by default, one count per
# instruction (-icount shift=0: 1000 million instructions per second of virtual time). A test
# that needs a realistic instruction rate sets LDM_QEMU_ICOUNT_SHIFT in its ENVIRONMENT (4: 62.5
# million per second, about a 72 MHz Cortex-M3 running from flash with wait states).
set(LDM_QEMU_RUNNER ${CMAKE_BINARY_DIR}/qemu-run.sh)
file(WRITE ${LDM_QEMU_RUNNER} [=[#!/bin/sh
# Generated by cmake/firmware_image.cmake: runs a firmware image under QEMU for ctest.
# Usage: [LDM_QEMU_ICOUNT_SHIFT=N] qemu-run.sh <machine> <image.elf>
# N (default 0): 2^-N instructions per ns of virtual time, 0..10.
machine=$1
image=$2
shift_n=${LDM_QEMU_ICOUNT_SHIFT:-0}
case $shift_n in
  [0-9]|10) ;;
  *) echo "qemu-run.sh: LDM_QEMU_ICOUNT_SHIFT must be 0..10 (got '$shift_n')" >&2; exit 2 ;;
esac
if ! command -v qemu-system-arm >/dev/null 2>&1; then
  echo "qemu-system-arm not found: install qemu-system-arm" \
       "(apt-get install qemu-system-arm, or scripts/setup-debian.sh)" >&2
  exit 2
fi
exec qemu-system-arm -M "$machine" -nographic -monitor none -serial none \
  -semihosting-config enable=on,target=native -icount shift="$shift_n",sleep=off -kernel "$image"
]=])

function(ldm_add_board board)
  cmake_parse_arguments(ARG "" "LINKER_SCRIPT;QEMU_MACHINE" "CPU_FLAGS;SOURCES;DEFINITIONS" ${ARGN})
  set(target ldm_board_${board})
  # The board's objects (startup, clocks, wiring) go into every image built for it.
  add_library(${target} OBJECT EXCLUDE_FROM_ALL
    ${ARG_SOURCES} ${LDM_BOARDS_COMMON_DIR}/reset.cpp ${LDM_BOARDS_COMMON_DIR}/handlers.cpp
    ${LDM_BOARDS_COMMON_DIR}/start_cause.cpp)
  target_include_directories(${target} PUBLIC ${CMAKE_CURRENT_SOURCE_DIR} ${LDM_BOARDS_COMMON_DIR})
  target_link_libraries(${target} PUBLIC ldm_firmware ldm_hal_stm32 ldm_hal_cortexm)
  target_compile_options(${target} PUBLIC ${ARG_CPU_FLAGS} ${LDM_FIRMWARE_COMPILE_OPTIONS})
  if(ARG_DEFINITIONS)
    target_compile_definitions(${target} PUBLIC ${ARG_DEFINITIONS})
  endif()
  get_filename_component(script ${ARG_LINKER_SCRIPT} ABSOLUTE)
  target_link_options(${target} INTERFACE ${ARG_CPU_FLAGS} ${LDM_FIRMWARE_LINK_OPTIONS}
    -T${script} -L${LDM_BOARDS_COMMON_DIR})
  set_target_properties(${target} PROPERTIES
    LDM_LINKER_SCRIPTS "${script};${LDM_BOARDS_COMMON_DIR}/sections.ld"
    LDM_QEMU_MACHINE "${ARG_QEMU_MACHINE}")
endfunction()

function(ldm_add_image name)
  cmake_parse_arguments(ARG "" "BOARD;MAX_FLASH;MAX_RAM" "SOURCES;LIBS" ${ARGN})
  set(board_target ldm_board_${ARG_BOARD})
  if(NOT TARGET ${board_target})
    message(FATAL_ERROR "ldm_add_image(${name}): unknown board '${ARG_BOARD}'")
  endif()
  get_target_property(machine ${board_target} LDM_QEMU_MACHINE)
  if(machine)
    # Initialises the image's CROSSCOMPILING_EMULATOR: add_test(COMMAND ${name}) runs it in QEMU.
    set(CMAKE_CROSSCOMPILING_EMULATOR /bin/sh ${LDM_QEMU_RUNNER} ${machine})
  endif()
  add_executable(${name} ${ARG_SOURCES})
  set_target_properties(${name} PROPERTIES SUFFIX .elf)
  target_link_libraries(${name} PRIVATE ${board_target} ${ARG_LIBS})
  target_link_options(${name} PRIVATE -Wl,-Map=$<TARGET_FILE_DIR:${name}>/${name}.map)
  get_target_property(scripts ${board_target} LDM_LINKER_SCRIPTS)
  set_property(TARGET ${name} APPEND PROPERTY LINK_DEPENDS ${scripts})

  set(check_args -DELF=$<TARGET_FILE:${name}> -DNM=${CMAKE_NM} -DSIZE=${LDM_ARM_SIZE})
  if(ARG_MAX_FLASH)
    list(APPEND check_args -DMAX_FLASH=${ARG_MAX_FLASH})
  endif()
  if(ARG_MAX_RAM)
    list(APPEND check_args -DMAX_RAM=${ARG_MAX_RAM})
  endif()
  add_custom_command(TARGET ${name} POST_BUILD
    COMMAND ${CMAKE_OBJCOPY} -O binary $<TARGET_FILE:${name}> $<TARGET_FILE_DIR:${name}>/${name}.bin
    COMMAND ${CMAKE_COMMAND} ${check_args} -P ${LDM_FIRMWARE_IMAGE_SCRIPT}
    VERBATIM)
endfunction()
