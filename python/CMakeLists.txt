# The figure-making script (python/imbue_plot.py) and its tests. It runs with
# Debian's /usr/bin/python3, which has python3-matplotlib and python3-numpy
# (scripts/install-deps.sh installs them); a python3 earlier on PATH may not.
set(IMBUE_PLOT_PYTHON /usr/bin/python3)

if(NOT EXISTS ${IMBUE_PLOT_PYTHON})
  message(WARNING "${IMBUE_PLOT_PYTHON} not found: the plotting tests are not registered")
  return()
endif()

# Hand-written run directories: every figure, panel counts, and bad inputs.
add_test(NAME plot_python_unit
         COMMAND ${IMBUE_PLOT_PYTHON} -m unittest discover -s ${CMAKE_CURRENT_SOURCE_DIR}/tests -v)

# Short real runs (one and two agents) through train, eval and plot.
add_test(NAME plot_real_run
         COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/tests/real_run_test.sh $<TARGET_FILE:imbue_cli>
                 ${PROJECT_SOURCE_DIR})

set_tests_properties(plot_python_unit plot_real_run PROPERTIES LABELS python TIMEOUT 600)
