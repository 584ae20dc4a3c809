# Who may include whom (README, Design): fails on any include of ours that climbs a layer.
#   firmware/units/ (ldm_units, the leaf): only itself.
#   hal/include/ (the capability concepts): the leaf and itself.
#   hal/<backend>/ (stm32, cortexm, fake, linux): the leaf, the concepts, itself (never the core).
#   firmware/include/ (the core): the leaf, the concepts (ldm/hal/*.hpp at the top level only),
#   itself; never a backend, never host/.
# cmake -DSOURCE_DIR=<repo> -P check_layers.cmake
set(leaf "ldm/(units|fixed|expected)\\.hpp")
set(concepts "ldm/hal/[a-z_]+\\.hpp")
set(rules
  "firmware/units/include|^${leaf}$"
  "hal/include|^(${leaf}|${concepts})$"
  "hal/stm32/include|^(${leaf}|${concepts}|ldm/hal/stm32/[a-z0-9_]+\\.hpp)$"
  "hal/cortexm/include|^(${leaf}|${concepts}|ldm/hal/cortexm/[a-z0-9_]+\\.hpp)$"
  "hal/fake/include|^(${leaf}|${concepts})$"
  "hal/linux|^(${leaf}|${concepts}|ldm/hal/linux/[a-z0-9_]+\\.hpp)$"
  "firmware/include|^(${leaf}|${concepts}|ldm/[a-z_]+\\.hpp)$")
set(problems "")
set(files_checked 0)
foreach(rule IN LISTS rules)
  string(REPLACE "|" ";" parts "${rule}")
  list(GET parts 0 dir)
  list(SUBLIST parts 1 -1 allowed_parts)
  list(JOIN allowed_parts "|" allowed)
  file(GLOB_RECURSE headers "${SOURCE_DIR}/${dir}/*.hpp" "${SOURCE_DIR}/${dir}/*.cpp")
  foreach(file IN LISTS headers)
    math(EXPR files_checked "${files_checked} + 1")
    file(STRINGS "${file}" lines REGEX "^#include \"")
    foreach(line IN LISTS lines)
      string(REGEX REPLACE "^#include \"([^\"]+)\".*" "\\1" included "${line}")
      if(NOT included MATCHES "${allowed}")
        file(RELATIVE_PATH rel "${SOURCE_DIR}" "${file}")
        list(APPEND problems "${rel} includes ${included}")
      endif()
      # The core's own headers must not be a backend's, nor host code's.
      if(dir STREQUAL "firmware/include" AND included MATCHES "^ldm/(hal/(stm32|cortexm|linux|fake)|host|sim)/")
        file(RELATIVE_PATH rel "${SOURCE_DIR}" "${file}")
        list(APPEND problems "${rel} (the core) includes the backend or host header ${included}")
      endif()
    endforeach()
  endforeach()
endforeach()
if(files_checked LESS 20)
  message(FATAL_ERROR "only ${files_checked} files found under ${SOURCE_DIR}: wrong SOURCE_DIR?")
endif()
if(problems)
  list(JOIN problems "\n  " text)
  message(FATAL_ERROR "layering violations:\n  ${text}")
endif()
message("layers: ${files_checked} files, every include stays within its layer")
