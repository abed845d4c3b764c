# The Python package uslc: the compiled module uslc._core (pybind11) and uslc/__init__.py, laid out
# in build/python/uslc/ (PYTHONPATH=build/python) and installed to USLC_PYTHON_INSTALL_DIR/uslc.
find_package(pybind11 CONFIG REQUIRED)
find_package(tomlplusplus REQUIRED)

set(USLC_PYTHON_PACKAGE_DIR ${PROJECT_BINARY_DIR}/python/uslc)
pybind11_add_module(uslc_python MODULE NO_EXTRAS
  src/module.cpp src/convert.cpp src/python_environment.cpp)
set_target_properties(uslc_python PROPERTIES OUTPUT_NAME _core
  LIBRARY_OUTPUT_DIRECTORY ${USLC_PYTHON_PACKAGE_DIR})
target_link_libraries(uslc_python PRIVATE uslc tomlplusplus::tomlplusplus)
target_compile_options(uslc_python PRIVATE -Wall -Wextra -Wpedantic)
configure_file(uslc/__init__.py ${USLC_PYTHON_PACKAGE_DIR}/__init__.py COPYONLY)

install(TARGETS uslc_python LIBRARY DESTINATION ${USLC_PYTHON_INSTALL_DIR}/uslc)
install(FILES uslc/__init__.py DESTINATION ${USLC_PYTHON_INSTALL_DIR}/uslc)
