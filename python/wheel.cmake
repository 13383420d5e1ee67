# What `pip install .` (pyproject.toml, scikit-build-core, which sets SKBUILD) puts
# in the wheel: the component python_wheel, the only one pyproject.toml installs.
# The pure-Python package python/imbue/ is added by scikit-build-core itself
# (wheel.packages). A venv then holds
#
#   VENV/lib/python3.X/site-packages/imbue/     python/imbue/*.py and the module _imbue
#   VENV/bin/imbue                              the command line (the wheel's scripts)
#   VENV/share/imbue/python/imbue_plot.py       what `imbue plot` and `imbue report` run,
#   VENV/share/imbue/python/imbue_figures/      and the package they draw with
#   VENV/share/imbue/configs/*.toml             the presets
#
# which is the layout of `cmake --install` (cmake/install.cmake) for bin/ and share/:
# the binary finds the plotting script at the same place relative to itself.
if(NOT TARGET imbue_python)
  message(FATAL_ERROR "the wheel needs the Python module: configure with -DIMBUE_PYTHON=ON")
endif()
if(NOT IMBUE_INSTALLED_PLOT_SCRIPT STREQUAL "../share/imbue/python/imbue_plot.py")
  message(FATAL_ERROR "the wheel lays the plotting script at ../share/imbue/python/imbue_plot.py from the "
                      "binary, the binary looks at ${IMBUE_INSTALLED_PLOT_SCRIPT}")
endif()

install(TARGETS imbue_python LIBRARY DESTINATION imbue COMPONENT python_wheel)
install(TARGETS imbue_cli RUNTIME DESTINATION ${SKBUILD_SCRIPTS_DIR} COMPONENT python_wheel)
install(PROGRAMS ${PROJECT_SOURCE_DIR}/python/imbue_plot.py ${PROJECT_SOURCE_DIR}/python/imbue_report_plot.py
        DESTINATION ${SKBUILD_DATA_DIR}/share/imbue/python COMPONENT python_wheel)
install(DIRECTORY ${PROJECT_SOURCE_DIR}/python/imbue_figures DESTINATION ${SKBUILD_DATA_DIR}/share/imbue/python
        COMPONENT python_wheel FILES_MATCHING PATTERN "*.py" PATTERN "__pycache__" EXCLUDE)
install(DIRECTORY ${PROJECT_SOURCE_DIR}/configs/ DESTINATION ${SKBUILD_DATA_DIR}/share/imbue/configs
        COMPONENT python_wheel FILES_MATCHING PATTERN "*.toml")
