# The Python module `forcefield` (docs/python.md): pybind11 from Debian (pybind11-dev,
# python3-pybind11) over the engine and the host libraries. The build tree's python/ folder is an
# importable package (PYTHONPATH=build/python): the compiled forcefield/_forcefield*.so beside the
# package's pure-Python files and its type stub, copied from python/module/forcefield/.
# The module's C++ core, forcefield.Volume's locks over the engine objects (src/volume.h): a
# library of its own, built in every configuration, so that the ThreadSanitizer build tests its
# threading rule (tests/engine_threading/test_python_volume.cpp) without Python.
add_library(forcefield_python_volume STATIC src/volume.cpp)
target_include_directories(forcefield_python_volume PUBLIC src)
target_link_libraries(forcefield_python_volume PUBLIC forcefield_engine forcefield_io forcefield_figures
                      forcefield_util PRIVATE forcefield_warnings)
if(NOT FORCEFIELD_BUILD_PYTHON)
  return()
endif()

find_package(Python3 3.9 REQUIRED COMPONENTS Interpreter Development.Module)
find_package(pybind11 2.10 CONFIG REQUIRED)

set(FORCEFIELD_PYTHON_PACKAGE_DIR ${CMAKE_BINARY_DIR}/python/forcefield)
# NO_EXTRAS: no link-time optimisation and no strip (pybind11's extras for release builds), so the
# module builds as fast as the rest and keeps its line tables.
pybind11_add_module(forcefield_python MODULE NO_EXTRAS src/module.cpp src/errors.cpp)
set_target_properties(forcefield_python PROPERTIES OUTPUT_NAME _forcefield
                      LIBRARY_OUTPUT_DIRECTORY ${FORCEFIELD_PYTHON_PACKAGE_DIR}
                      CXX_VISIBILITY_PRESET hidden VISIBILITY_INLINES_HIDDEN ON)
target_link_libraries(forcefield_python PRIVATE forcefield_python_volume forcefield_engine forcefield_io
                      forcefield_scene forcefield_figures forcefield_util forcefield_warnings)

foreach(file __init__.py _forcefield.pyi py.typed)
  configure_file(forcefield/${file} ${FORCEFIELD_PYTHON_PACKAGE_DIR}/${file} COPYONLY)
endforeach()
