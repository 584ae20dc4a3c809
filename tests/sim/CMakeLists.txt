# ldm-sim's command-line tests: they run the built binary (errors, CSV against the paper's closed
# forms, JSON metrics, paper mode with its PNGs, model error and the input-shaped moves, the
# robustness sweep, the calibration apart from the plant and the current sense); the shapers' own
# tests call ldm_shaping.
find_package(nlohmann_json REQUIRED)

ldm_add_test(test_sim_cli
  SOURCES sim_cli.cpp test_cli_calibration.cpp test_cli_errors.cpp test_cli_exit.cpp test_cli_limits.cpp
          test_ideal_csv.cpp test_json.cpp test_paper.cpp test_robustness.cpp test_shaping.cpp
  LIBS ldm_analysis ldm_shaping nlohmann_json::nlohmann_json)
target_compile_definitions(test_sim_cli PRIVATE LDM_SIM_EXE="$<TARGET_FILE:ldm-sim>")
add_dependencies(test_sim_cli ldm-sim)

# The images' calibration constants against the simulator's calibration function.
ldm_add_test(test_calibration SOURCES test_calibration.cpp LIBS ldm_sim)
target_include_directories(test_calibration PRIVATE ${PROJECT_SOURCE_DIR}/boards/common)

# The robust planner's claims through the simulator's closed loop (sim::run), on plants off its
# design samples, against the minimax bound and the shapers.
ldm_add_test(test_robust_moves SOURCES test_robust_moves.cpp LIBS ldm_sim ldm_robust ldm_analysis)

# `ldm-sim identify` and host/identify: recordings of the simulator with noise added, identified
# against the firmware's calibration; the plant file's round trip; bad input.
ldm_add_test(test_identify SOURCES sim_cli.cpp test_identify.cpp
  LIBS ldm_identify ldm_sim ldm_plant_file nlohmann_json::nlohmann_json)
target_compile_definitions(test_identify PRIVATE LDM_SIM_EXE="$<TARGET_FILE:ldm-sim>")
add_dependencies(test_identify ldm-sim)

# The static duty-to-position curve through the simulator's closed loop (sim::run): a plant with a
# hardening spring and a falling force constant, the linear gain against a table measured from it;
# the host plant's stroke-dependent terms and the run's refusal of bad tables.
ldm_add_test(test_curve_moves SOURCES test_curve_moves.cpp LIBS ldm_sim ldm_plant ldm_analysis)

# Sensorless identification (host/identify/current.hpp): omega and zeta from the coil current of
# the full plant under switching PWM, read through the fake current-sense ADC.
# The identification's input edge under attack: seeded random mutations of good position and
# current recordings through the parsers, the checks and the fits (one line or a model in range).
ldm_add_test(test_identify_mutations SOURCES test_identify_mutations.cpp LIBS ldm_identify)

ldm_add_test(test_identify_current SOURCES sim_cli.cpp test_identify_current.cpp
  LIBS ldm_identify ldm_plant ldm_hal_fake nlohmann_json::nlohmann_json)
target_compile_definitions(test_identify_current PRIVATE LDM_SIM_EXE="$<TARGET_FILE:ldm-sim>")
add_dependencies(test_identify_current ldm-sim)

# The check that an identified model is good enough to plan with (issue 11): moves planned on the
# model identified from a noisy recording against moves planned on the true plant, both played on
# the true plant through sim::run (the full default plant and the lightly damped one).
ldm_add_test(test_identified_moves SOURCES test_identified_moves.cpp
  LIBS ldm_sim ldm_sim_identified ldm_identify ldm_analysis ldm_plant)
