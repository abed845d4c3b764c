cmake_minimum_required(VERSION 3.25)
project(uslc VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(USLC_BUILD_TESTS "Build the GoogleTest suite" ON)
option(USLC_BUILD_BENCHMARKS "Build the Google Benchmark suite" ON)
option(USLC_BUILD_APPS "Build the uslc command-line tool" ON)
option(USLC_BUILD_EXAMPLES "Build the example programs (the tests use the example plant peer)" ON)
option(USLC_SANITIZE "Build with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)
# The Python module (python/), for Debian's /usr/bin/python3 (the python3 first on PATH may be
# another interpreter without numpy): on when pybind11 is found; off in the sanitizer build (an
# ASan module does not load into a plain interpreter).
set(USLC_PYTHON_EXECUTABLE /usr/bin/python3 CACHE FILEPATH "The interpreter the Python module is built for")
set(USLC_PYTHON_DEFAULT OFF)
if(NOT USLC_SANITIZE AND NOT DEFINED USLC_BUILD_PYTHON OR USLC_BUILD_PYTHON)
  set(PYTHON_EXECUTABLE ${USLC_PYTHON_EXECUTABLE})  # pybind11's FindPythonLibsNew
  set(Python_EXECUTABLE ${USLC_PYTHON_EXECUTABLE})  # FindPython
  find_package(pybind11 CONFIG QUIET)
  set(USLC_PYTHON_DEFAULT ${pybind11_FOUND})
endif()
option(USLC_BUILD_PYTHON "Build the Python module uslc (pybind11)" ${USLC_PYTHON_DEFAULT})
option(USLC_CCACHE "Compile through ccache when it is installed (repeated builds, CI)" ON)
if(USLC_CCACHE AND NOT CMAKE_CXX_COMPILER_LAUNCHER)
  find_program(USLC_CCACHE_PROGRAM ccache)
  if(USLC_CCACHE_PROGRAM)
    set(CMAKE_CXX_COMPILER_LAUNCHER ${USLC_CCACHE_PROGRAM})
  endif()
endif()

set(CMAKE_RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bin)

if(USLC_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined)
  add_link_options(-fsanitize=address,undefined)
endif()

find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(Boost 1.74 REQUIRED)
find_package(muparser REQUIRED)
find_package(nlohmann_json 3 REQUIRED)
find_package(tomlplusplus REQUIRED)
find_package(Threads REQUIRED)
find_package(NLopt REQUIRED)

include(GNUInstallDirs)

# The library: every source under src/ belongs to it.
file(GLOB_RECURSE USLC_SOURCES CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/src/*.cpp)
add_library(uslc ${USLC_SOURCES})
add_library(uslc::uslc ALIAS uslc)
target_include_directories(uslc PUBLIC
  $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}/include>
  $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_link_libraries(uslc PUBLIC Eigen3::Eigen Boost::headers Threads::Threads nlohmann_json::nlohmann_json
  PRIVATE muparser::muparser tomlplusplus::tomlplusplus NLopt::nlopt)
target_compile_options(uslc PRIVATE -Wall -Wextra -Wpedantic)
set_target_properties(uslc PROPERTIES POSITION_INDEPENDENT_CODE ON)

# Where the data files (the shipped policy, the cases) are installed, and where the library
# looks for them relative to the installed CLI and Python module (tuning/data_files.hpp).
set(USLC_DATA_INSTALL_DIR ${CMAKE_INSTALL_DATADIR}/uslc)
set(USLC_PYTHON_INSTALL_DIR lib/python3/dist-packages CACHE STRING
    "Install folder of the Python package, relative to the prefix (Debian's /usr/bin/python3 layout)")
file(RELATIVE_PATH USLC_DATA_FROM_BINDIR /prefix/${CMAKE_INSTALL_BINDIR} /prefix/${USLC_DATA_INSTALL_DIR})
file(RELATIVE_PATH USLC_DATA_FROM_PYTHONDIR /prefix/${USLC_PYTHON_INSTALL_DIR}/uslc /prefix/${USLC_DATA_INSTALL_DIR})
set_property(SOURCE src/tuning/data_files.cpp APPEND PROPERTY COMPILE_DEFINITIONS
  USLC_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
  USLC_INSTALL_DATA_DIR="${CMAKE_INSTALL_FULL_DATADIR}/uslc"
  USLC_DATA_FROM_BINDIR="${USLC_DATA_FROM_BINDIR}"
  USLC_DATA_FROM_PYTHONDIR="${USLC_DATA_FROM_PYTHONDIR}")
install(FILES models/uslc-policy.json DESTINATION ${USLC_DATA_INSTALL_DIR}/models)
install(DIRECTORY cases DESTINATION ${USLC_DATA_INSTALL_DIR} FILES_MATCHING PATTERN "*.toml")

install(TARGETS uslc EXPORT uslcTargets
  ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR}
  LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR})
install(DIRECTORY include/uslc DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
install(EXPORT uslcTargets NAMESPACE uslc:: DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/uslc)
include(CMakePackageConfigHelpers)
configure_package_config_file(cmake/uslcConfig.cmake.in ${CMAKE_BINARY_DIR}/uslcConfig.cmake
  INSTALL_DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/uslc)
write_basic_package_version_file(${CMAKE_BINARY_DIR}/uslcConfigVersion.cmake COMPATIBILITY SameMajorVersion)
install(FILES ${CMAKE_BINARY_DIR}/uslcConfig.cmake ${CMAKE_BINARY_DIR}/uslcConfigVersion.cmake
  DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/uslc)

if(USLC_BUILD_APPS)
  find_package(CLI11 REQUIRED)
  find_package(fmt REQUIRED)
  file(GLOB USLC_APP_SOURCES CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/apps/uslc/*.cpp)
  # uslc --version: the project's version and, if git knows the checkout at configure time, its
  # describe. A generated source of its own, so a new describe recompiles one file.
  set(USLC_GIT_DESCRIBE "")
  find_package(Git QUIET)
  if(GIT_FOUND)
    execute_process(COMMAND ${GIT_EXECUTABLE} describe --always --dirty --tags
                    WORKING_DIRECTORY ${PROJECT_SOURCE_DIR} RESULT_VARIABLE describe_status
                    OUTPUT_VARIABLE describe_text OUTPUT_STRIP_TRAILING_WHITESPACE ERROR_QUIET)
    if(describe_status EQUAL 0)
      # A tag may hold any character but a few; the text goes into a C++ string literal.
      string(REGEX REPLACE "[^A-Za-z0-9._+-]" "_" USLC_GIT_DESCRIBE "${describe_text}")
    endif()
  endif()
  configure_file(cmake/version.cpp.in ${CMAKE_BINARY_DIR}/generated/uslc_version.cpp @ONLY)
  add_executable(uslc_cli ${USLC_APP_SOURCES} ${CMAKE_BINARY_DIR}/generated/uslc_version.cpp)
  set_target_properties(uslc_cli PROPERTIES OUTPUT_NAME uslc)
  target_link_libraries(uslc_cli PRIVATE uslc CLI11::CLI11 nlohmann_json::nlohmann_json fmt::fmt)
  target_compile_options(uslc_cli PRIVATE -Wall -Wextra -Wpedantic)
  target_compile_definitions(uslc_cli PRIVATE USLC_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
  # uslc dataset under mpirun: rank r makes shard r/K, rank 0 writes. AUTO: when MPI is found.
  set(USLC_WITH_MPI AUTO CACHE STRING "Build uslc dataset with MPI: ON, OFF or AUTO")
  if(USLC_WITH_MPI STREQUAL "AUTO")
    find_package(MPI QUIET COMPONENTS CXX)
  elseif(USLC_WITH_MPI)
    find_package(MPI REQUIRED COMPONENTS CXX)
  endif()
  if(MPI_CXX_FOUND AND (USLC_WITH_MPI STREQUAL "AUTO" OR USLC_WITH_MPI))
    target_link_libraries(uslc_cli PRIVATE MPI::MPI_CXX)
    target_compile_definitions(uslc_cli PRIVATE USLC_WITH_MPI=1)
  endif()
  install(TARGETS uslc_cli RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
endif()

if(USLC_BUILD_PYTHON AND USLC_SANITIZE)
  message(STATUS "uslc: no Python module in the sanitizer build")
elseif(USLC_BUILD_PYTHON)
  add_subdirectory(python)
endif()

# Before the tests: they use the example plant peer when it is built.
if(USLC_BUILD_EXAMPLES)
  add_subdirectory(examples)
endif()

if(USLC_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()

if(USLC_BUILD_BENCHMARKS)
  add_subdirectory(bench)
endif()
