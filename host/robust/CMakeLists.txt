# The minimax settling bound over a sampled uncertainty set and the robust planner (staged
# profiles the firmware plays): feasibility LPs solved by GLPK.
find_library(GLPK_LIBRARY glpk)
find_path(GLPK_INCLUDE_DIR glpk.h)
if(NOT GLPK_LIBRARY OR NOT GLPK_INCLUDE_DIR)
  message(FATAL_ERROR "GLPK not found (library or glpk.h): install the Debian package libglpk-dev")
endif()
add_library(ldm_robust STATIC src/minimax.cpp src/staged.cpp)
target_include_directories(ldm_robust PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_include_directories(ldm_robust PRIVATE ${GLPK_INCLUDE_DIR})
target_link_libraries(ldm_robust PRIVATE ${GLPK_LIBRARY})
