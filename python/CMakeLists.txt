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
# The numpy grid (examples/numpy_grid.py) replays the command line's trajectories.
set_tests_properties(plot_python_unit PROPERTIES ENVIRONMENT "IMBUE_CLI=$<TARGET_FILE:imbue_cli>")

# The Python package's tests (pytest, python/tests/api), where it is built.
if(TARGET imbue_python)
  set(IMBUE_PYTEST_ENV "PYTHONPATH=${PROJECT_BINARY_DIR}/python" "IMBUE_CLI=$<TARGET_FILE:imbue_cli>")
  add_test(NAME python_api_unit
           COMMAND ${IMBUE_PLOT_PYTHON} -m pytest -q -p no:cacheprovider -m "not long"
                   ${CMAKE_CURRENT_SOURCE_DIR}/tests/api)
  add_test(NAME python_api_long
           COMMAND ${IMBUE_PLOT_PYTHON} -m pytest -q -p no:cacheprovider -m long ${CMAKE_CURRENT_SOURCE_DIR}/tests/api)
  # Installed into a fresh virtual environment and imported there.
  add_test(NAME python_install_venv
           COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/tests/install_venv_test.sh ${PROJECT_BINARY_DIR}
                   ${PROJECT_SOURCE_DIR})
  set_tests_properties(python_api_unit PROPERTIES LABELS "unit;python" TIMEOUT 600 ENVIRONMENT "${IMBUE_PYTEST_ENV}")
  set_tests_properties(python_api_long PROPERTIES LABELS "long;python" TIMEOUT 900 ENVIRONMENT "${IMBUE_PYTEST_ENV}")
  set_tests_properties(python_install_venv PROPERTIES LABELS "install;python" TIMEOUT 600)
endif()
