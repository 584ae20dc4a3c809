# ldm-sim: the simulator (firmware in the loop with the host plant), the paper reproduction, the
# robustness sweep and the identification of a recording.
find_package(CLI11 CONFIG REQUIRED)
find_package(tomlplusplus REQUIRED)
find_package(nlohmann_json REQUIRED)

add_library(ldm_sim STATIC src/runner.cpp)
target_include_directories(ldm_sim PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(ldm_sim PUBLIC ldm_firmware ldm_hal_fake ldm_plant ldm_analysis ldm_shaping ldm_robust PRIVATE ldm_host_text)

# The plant file reader (TOML), for ldm-sim and ldm-node.
add_library(ldm_plant_file STATIC src/plant_file.cpp)
target_include_directories(ldm_plant_file PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/src)
target_link_libraries(ldm_plant_file PUBLIC ldm_plant PRIVATE tomlplusplus::tomlplusplus)

# The plant file of an identification (host/identify's fit as a plant and an [identified] table),
# for `ldm-sim identify --out` and the tests that plan with an identified calibration.
add_library(ldm_sim_identified STATIC src/identified_plant.cpp)
target_include_directories(ldm_sim_identified PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/src)
target_link_libraries(ldm_sim_identified PUBLIC ldm_identify ldm_plant_file ldm_plant)

add_executable(ldm-sim
  src/identify.cpp
  src/main.cpp
  src/options.cpp
  src/out_files.cpp
  src/output.cpp
  src/paper.cpp
  src/robustness.cpp)
target_link_libraries(ldm-sim PRIVATE ldm_sim ldm_plant_file ldm_sim_identified ldm_robust ldm_identify ldm_host_text CLI11::CLI11 tomlplusplus::tomlplusplus
                      nlohmann_json::nlohmann_json)
# The plot scripts are found next to the binary (copied there below) or, failing that, at their
# source paths as this build saw them.
target_compile_definitions(ldm-sim PRIVATE
  LDM_VERSION="${PROJECT_VERSION}"
  LDM_PLOT_SCRIPT_SOURCE="${CMAKE_CURRENT_SOURCE_DIR}/plot_paper.py"
  LDM_ROBUSTNESS_PLOT_SCRIPT_SOURCE="${CMAKE_CURRENT_SOURCE_DIR}/plot_robustness.py")

if(CMAKE_RUNTIME_OUTPUT_DIRECTORY)
  set(ldm_sim_bin_dir ${CMAKE_RUNTIME_OUTPUT_DIRECTORY})
else()
  set(ldm_sim_bin_dir ${CMAKE_CURRENT_BINARY_DIR})
endif()
set(ldm_sim_plot_scripts)
foreach(script plot_paper.py plot_robustness.py)
  add_custom_command(
    OUTPUT ${ldm_sim_bin_dir}/${script}
    COMMAND ${CMAKE_COMMAND} -E copy ${CMAKE_CURRENT_SOURCE_DIR}/${script} ${ldm_sim_bin_dir}/${script}
    DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/${script}
    COMMENT "Copying ${script} next to ldm-sim")
  list(APPEND ldm_sim_plot_scripts ${ldm_sim_bin_dir}/${script})
endforeach()
add_custom_target(ldm-sim-plot-script DEPENDS ${ldm_sim_plot_scripts})
add_dependencies(ldm-sim ldm-sim-plot-script)
