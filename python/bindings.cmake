# The Python package `imbue` (IMBUE_PYTHON=ON): the pybind11 module _imbue
# (python/src/) and the pure-Python layer over it (python/imbue/), both laid
# out as one importable package in BUILD/python/imbue, so that
#
#   PYTHONPATH=BUILD/python /usr/bin/python3 -c "import imbue"
#
# works from the build tree, and installed into
# PREFIX/lib/python3.X/site-packages/imbue (IMBUE_PYTHON_INSTALL_DIR), which is
# a virtual environment's own site-packages when PREFIX is the environment.
find_package(Python3 REQUIRED COMPONENTS Interpreter Development.Module)
find_package(pybind11 2.6 REQUIRED CONFIG)

# The module links the static library into a shared object.
set_target_properties(imbue PROPERTIES POSITION_INDEPENDENT_CODE ON)

# NO_EXTRAS: no link-time optimization (the work is in the static library) and a quicker build.
pybind11_add_module(imbue_python MODULE NO_EXTRAS python/src/module.cc python/src/python_env.cc)
set_target_properties(imbue_python PROPERTIES
  OUTPUT_NAME _imbue
  LIBRARY_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/python/imbue)
target_link_libraries(imbue_python PRIVATE imbue)
target_compile_options(imbue_python PRIVATE -Wall -Wextra -Wno-maybe-uninitialized)

file(GLOB IMBUE_PYTHON_SOURCES CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/python/imbue/*.py)
set(IMBUE_PYTHON_COPIES)
foreach(source ${IMBUE_PYTHON_SOURCES})
  get_filename_component(name ${source} NAME)
  set(copy ${PROJECT_BINARY_DIR}/python/imbue/${name})
  add_custom_command(OUTPUT ${copy} COMMAND ${CMAKE_COMMAND} -E copy_if_different ${source} ${copy}
                     DEPENDS ${source} COMMENT "" VERBATIM)
  list(APPEND IMBUE_PYTHON_COPIES ${copy})
endforeach()
add_custom_target(imbue_python_package ALL DEPENDS ${IMBUE_PYTHON_COPIES})
add_dependencies(imbue_python imbue_python_package)

set(IMBUE_PYTHON_INSTALL_DIR
    lib/python${Python3_VERSION_MAJOR}.${Python3_VERSION_MINOR}/site-packages
    CACHE STRING "Where, under the install prefix, the Python package goes")
install(TARGETS imbue_python LIBRARY DESTINATION ${IMBUE_PYTHON_INSTALL_DIR}/imbue)
install(FILES ${IMBUE_PYTHON_SOURCES} DESTINATION ${IMBUE_PYTHON_INSTALL_DIR}/imbue)
