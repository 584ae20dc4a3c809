# Runs the trace image under QEMU and ldm-trace-host (rebuilt first) with the image's PWM period,
# and fails unless the two print the same lines and each holds at least the bridge events the
# sequence must produce (tests/common/trace_sequence.hpp: kMinTraceEvents, printed by both as
# `minimum_events N`). Prints `figure trace_events N events (limit >= MIN)`.
# cmake -DHOST= -DRUNNER= -DMACHINE= -DIMAGE= -P this file
cmake_minimum_required(VERSION 3.25)  # script mode: today's policies (CMP0007: lists keep empty elements)

# Bring the host program up to date first, so the comparison never uses a stale build.
get_filename_component(host_bin_dir "${HOST}" DIRECTORY)
get_filename_component(host_build_dir "${host_bin_dir}" DIRECTORY)
if(EXISTS "${host_build_dir}/CMakeCache.txt")
  execute_process(COMMAND "${CMAKE_COMMAND}" --build "${host_build_dir}" --target ldm-trace-host
                  OUTPUT_QUIET RESULT_VARIABLE build_rc)
  if(NOT build_rc EQUAL 0)
    message(FATAL_ERROR "could not build ldm-trace-host in ${host_build_dir}")
  endif()
endif()
if(NOT EXISTS "${HOST}")
  message(FATAL_ERROR "host trace program not found at ${HOST}: build the host first "
                      "(cmake --preset default && cmake --build --preset default; scripts/test.sh does)")
endif()
# Semihosting output reaches QEMU's stderr under -nographic: take both streams.
execute_process(COMMAND /bin/sh "${RUNNER}" "${MACHINE}" "${IMAGE}"
                OUTPUT_VARIABLE image_out ERROR_VARIABLE image_out RESULT_VARIABLE image_rc TIMEOUT 50)
if(NOT image_rc EQUAL 0)
  message(FATAL_ERROR "trace image failed (status ${image_rc}): ${image_out}")
endif()
string(REGEX MATCH "^period ([0-9]+)\nminimum_events ([0-9]+)\n" _ "${image_out}")
if(NOT CMAKE_MATCH_1 OR NOT CMAKE_MATCH_2)
  message(FATAL_ERROR "trace image printed no 'period N' and 'minimum_events N' first lines:\n${image_out}")
endif()
set(period ${CMAKE_MATCH_1})
set(min_events ${CMAKE_MATCH_2})
execute_process(COMMAND "${HOST}" --period ${period}
                OUTPUT_VARIABLE host_out RESULT_VARIABLE host_rc)
if(NOT host_rc EQUAL 0)
  message(FATAL_ERROR "ldm-trace-host failed (status ${host_rc})")
endif()

# The bridge events of a trace: lines "TICK KIND VALUE", KIND one of C D E X.
function(count_events text out)
  string(REGEX MATCHALL "(^|\n)[0-9]+ [CDEX] [0-9]+" events "${text}")
  list(LENGTH events n)
  set(${out} ${n} PARENT_SCOPE)
endfunction()
count_events("${image_out}" n_image_events)
count_events("${host_out}" n_host_events)
message("figure trace_events ${n_image_events} events (limit >= ${min_events})")
if(n_image_events LESS min_events OR n_host_events LESS min_events)
  message(FATAL_ERROR "a trace holds fewer bridge events than the sequence must produce (${min_events}): "
                      "QEMU ${n_image_events}, host ${n_host_events}")
endif()

string(REPLACE "\n" ";" image_lines "${image_out}")
string(REPLACE "\n" ";" host_lines "${host_out}")
list(LENGTH image_lines n_image)
list(LENGTH host_lines n_host)
if(NOT image_out STREQUAL host_out)
  set(i 0)
  while(i LESS n_image AND i LESS n_host)
    list(GET image_lines ${i} a)
    list(GET host_lines ${i} b)
    if(NOT a STREQUAL b)
      math(EXPR line "${i} + 1")
      message(FATAL_ERROR "traces differ at line ${line}: QEMU '${a}', host '${b}'")
    endif()
    math(EXPR i "${i} + 1")
  endwhile()
  message(FATAL_ERROR "traces differ in length: QEMU ${n_image} lines, host ${n_host}")
endif()
message("traces identical: ${n_image_events} bridge events and the final status")
