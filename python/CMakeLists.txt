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

# imbue against the real packages it claims to match (python/tests/interop): PettingZoo's own
# parallel_api_test and seed test on every built-in kind, gymnasium spaces, and spread stepped beside
# simple_spread_v3 (mpe2) and simple_spread_v2 (PettingZoo 1.22.3). They run with the interpreters of
# the test venvs scripts/install-python-test-deps.sh makes in the build folder, and are skipped
# (exit 77), saying what is missing, where a venv is absent, as on a machine without PyPI.
if(TARGET imbue_python)
  set(IMBUE_INTEROP ${CMAKE_CURRENT_SOURCE_DIR}/tests/interop)
  set(IMBUE_TEST_VENV ${PROJECT_BINARY_DIR}/python-test-venv)
  add_test(NAME python_interop_pettingzoo_api
           COMMAND bash ${IMBUE_INTEROP}/run.sh ${IMBUE_TEST_VENV} pettingzoo,gymnasium
                   ${IMBUE_INTEROP}/test_pettingzoo_api.py)
  add_test(NAME python_interop_spread_v3
           COMMAND bash ${IMBUE_INTEROP}/run.sh ${IMBUE_TEST_VENV} pettingzoo,mpe2,gymnasium -s
                   ${IMBUE_INTEROP}/test_spread_vs_pettingzoo.py)
  add_test(NAME python_interop_spread_v2
           COMMAND bash ${IMBUE_INTEROP}/run.sh ${IMBUE_TEST_VENV}-v2 pettingzoo,gymnasium,pygame -s
                   ${IMBUE_INTEROP}/test_spread_vs_pettingzoo.py)
  set_tests_properties(python_interop_pettingzoo_api python_interop_spread_v3 python_interop_spread_v2
                       PROPERTIES LABELS "python;interop" TIMEOUT 600 SKIP_RETURN_CODE 77
                                  ENVIRONMENT "PYTHONPATH=${PROJECT_BINARY_DIR}/python;IMBUE_CLI=$<TARGET_FILE:imbue_cli>")
  set_property(TEST python_interop_spread_v3 APPEND PROPERTY ENVIRONMENT IMBUE_SPREAD_REFERENCE=v3)
  set_property(TEST python_interop_spread_v2 APPEND PROPERTY ENVIRONMENT IMBUE_SPREAD_REFERENCE=v2)
endif()

# `pip install .` (pyproject.toml) into a fresh venv, then import imbue and the venv's own imbue
# command (train, eval, plot). It builds the whole module once, with all cores; skipped (77) where
# PyPI cannot be reached. `ctest -L pip` runs it alone; CI runs it with the rest (about 3.5 min).
add_test(NAME python_pip_install
         COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/tests/pip_install_test.sh ${PROJECT_SOURCE_DIR})
set_tests_properties(python_pip_install PROPERTIES LABELS "python;long;pip" TIMEOUT 1800 SKIP_RETURN_CODE 77)
