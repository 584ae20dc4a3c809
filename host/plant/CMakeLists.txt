# The host plant model: the double-precision judge of the firmware (ideal and full models).
add_library(ldm_plant STATIC
  src/params.cpp
  src/default_plant.cpp
  src/ideal_plant.cpp
  src/full_plant.cpp
  src/static_curve.cpp)
target_include_directories(ldm_plant PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
