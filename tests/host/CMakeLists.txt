ldm_add_test(test_analysis SOURCES test_metrics.cpp test_reference.cpp test_fit.cpp LIBS ldm_analysis)
ldm_add_test(test_plant SOURCES test_plant_ideal.cpp test_plant_full.cpp LIBS ldm_plant)
