# Host analysis: step metrics, bang-bang reference, the paper's closed forms, Table 1 fit.
add_library(ldm_analysis STATIC
  src/metrics.cpp
  src/reference.cpp
  src/fit.cpp)
target_include_directories(ldm_analysis PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(ldm_analysis PUBLIC ldm_plant)
