# Runs the SLCAN session (ldm-slcan-session, host build, rebuilt first) against the session
# image under QEMU, passing its verdict and output on.
# cmake -DHOST= -DMACHINE= -DIMAGE= -P this file
cmake_minimum_required(VERSION 3.25)

# Bring the host program up to date first, so the session never runs a stale build.
get_filename_component(host_bin_dir "${HOST}" DIRECTORY)
get_filename_component(host_build_dir "${host_bin_dir}" DIRECTORY)
if(EXISTS "${host_build_dir}/CMakeCache.txt")
  execute_process(COMMAND "${CMAKE_COMMAND}" --build "${host_build_dir}" --target ldm-slcan-session
                  OUTPUT_QUIET RESULT_VARIABLE build_rc)
  if(NOT build_rc EQUAL 0)
    message(FATAL_ERROR "could not build ldm-slcan-session in ${host_build_dir}")
  endif()
endif()
if(NOT EXISTS "${HOST}")
  message(FATAL_ERROR "host session program not found at ${HOST}: build the host first "
                      "(cmake --preset default && cmake --build --preset default; scripts/test.sh does)")
endif()
execute_process(COMMAND "${HOST}" --machine "${MACHINE}" --image "${IMAGE}"
                RESULT_VARIABLE rc TIMEOUT 55)
if(NOT rc EQUAL 0)
  message(FATAL_ERROR "the SLCAN session failed (status ${rc})")
endif()
