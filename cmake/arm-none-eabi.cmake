# CMake toolchain file for Debian's bare-metal Arm GCC (gcc-arm-none-eabi, with newlib and
# libstdc++ from libnewlib-arm-none-eabi and libstdc++-arm-none-eabi-newlib). It names the tools
# only: CPU, float ABI and linker script are per board (cmake/firmware_image.cmake, boards/).
set(CMAKE_SYSTEM_NAME Generic)
set(CMAKE_SYSTEM_PROCESSOR arm)

find_program(LDM_ARM_GXX arm-none-eabi-g++)
if(NOT LDM_ARM_GXX)
  message(FATAL_ERROR "arm-none-eabi-g++ not found: install gcc-arm-none-eabi, libnewlib-arm-none-eabi "
                      "and libstdc++-arm-none-eabi-newlib (scripts/setup-debian.sh does)")
endif()
get_filename_component(_ldm_arm_bin "${LDM_ARM_GXX}" DIRECTORY)

set(CMAKE_C_COMPILER ${_ldm_arm_bin}/arm-none-eabi-gcc)
set(CMAKE_CXX_COMPILER ${LDM_ARM_GXX})
set(CMAKE_ASM_COMPILER ${_ldm_arm_bin}/arm-none-eabi-gcc)
set(CMAKE_OBJCOPY ${_ldm_arm_bin}/arm-none-eabi-objcopy CACHE FILEPATH "objcopy for images")
set(CMAKE_NM ${_ldm_arm_bin}/arm-none-eabi-nm CACHE FILEPATH "nm for the image symbol check")
set(LDM_ARM_SIZE ${_ldm_arm_bin}/arm-none-eabi-size CACHE FILEPATH "size for the image report")

# Compiler checks cannot link: there is no startup code or linker script at that point.
set(CMAKE_TRY_COMPILE_TARGET_TYPE STATIC_LIBRARY)

# Never pick up the host's libraries or headers.
set(CMAKE_FIND_ROOT_PATH_MODE_PROGRAM NEVER)
set(CMAKE_FIND_ROOT_PATH_MODE_LIBRARY ONLY)
set(CMAKE_FIND_ROOT_PATH_MODE_INCLUDE ONLY)
set(CMAKE_FIND_ROOT_PATH_MODE_PACKAGE ONLY)
