# libFuzzer targets of uslc's input readers (docs/SECURITY.md, "Fuzzing"): a project of its own,
# built with clang (-fsanitize=fuzzer,address,undefined), so the normal g++ build is untouched.
#   cmake -S tests/fuzz -B build-fuzz -DCMAKE_CXX_COMPILER=clang++ && cmake --build build-fuzz
# tests/fuzz/run.sh builds and runs every target for a bounded time (CI). The same targets are
# built by the normal build as plain replay programs (tests/CMakeLists.txt) that run the corpus
# and regression inputs.
cmake_minimum_required(VERSION 3.25)
project(uslc_fuzz LANGUAGES CXX)

if(NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
  message(FATAL_ERROR "tests/fuzz needs clang (libFuzzer): -DCMAKE_CXX_COMPILER=clang++")
endif()
set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE None)
endif()
find_program(USLC_CCACHE_PROGRAM ccache)
if(USLC_CCACHE_PROGRAM AND NOT CMAKE_CXX_COMPILER_LAUNCHER)
  set(CMAKE_CXX_COMPILER_LAUNCHER ${USLC_CCACHE_PROGRAM})
endif()

get_filename_component(USLC_ROOT ${CMAKE_CURRENT_SOURCE_DIR}/../.. ABSOLUTE)
find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(Boost 1.74 REQUIRED)
find_package(muparser REQUIRED)
find_package(nlohmann_json 3 REQUIRED)
find_package(tomlplusplus REQUIRED)

# -O1 -g1: fast enough to fuzz, line tables for the reports. Every UB report is fatal.
set(USLC_FUZZ_FLAGS -O1 -g1 -fno-omit-frame-pointer -fsanitize=address,undefined
                    -fno-sanitize-recover=undefined)

# Only the library sources the targets reach (the whole library takes several minutes to build
# with the sanitizers); the linker takes from it what each target needs.
set(USLC_FUZZ_SOURCES
  control/pid.cpp experiment/step_experiment.cpp metrics/cost.cpp
  plant/nonlinear_plant.cpp plant/plant.cpp plant/state_space.cpp plant/transfer_function.cpp
  plant/transfer_function_parser.cpp plant/uncertainty.cpp
  policy/features.cpp policy/mlp.cpp policy/model_file.cpp policy/policy.cpp io/files.cpp
  support/shown_input.cpp training/dataset_reader.cpp tuning/case_file.cpp tuning/environment.cpp tuning/data_files.cpp
  tuning/process_environment.cpp tuning/safety.cpp)
list(TRANSFORM USLC_FUZZ_SOURCES PREPEND ${USLC_ROOT}/src/)
add_library(uslc_fuzz_lib STATIC ${USLC_FUZZ_SOURCES})
target_include_directories(uslc_fuzz_lib PUBLIC ${USLC_ROOT}/include)
target_compile_options(uslc_fuzz_lib PUBLIC ${USLC_FUZZ_FLAGS} -fsanitize=fuzzer-no-link)
target_link_options(uslc_fuzz_lib PUBLIC -fsanitize=address,undefined)
target_link_libraries(uslc_fuzz_lib PUBLIC Eigen3::Eigen Boost::headers nlohmann_json::nlohmann_json
  muparser::muparser tomlplusplus::tomlplusplus)

# One program per tests/fuzz/targets/<name>.cpp: fuzz_<name>.
file(GLOB USLC_FUZZ_TARGETS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/targets/*.cpp)
foreach(source ${USLC_FUZZ_TARGETS})
  get_filename_component(name ${source} NAME_WE)
  add_executable(fuzz_${name} ${source})
  target_link_libraries(fuzz_${name} PRIVATE uslc_fuzz_lib)
  target_compile_options(fuzz_${name} PRIVATE -fsanitize=fuzzer)
  target_link_options(fuzz_${name} PRIVATE -fsanitize=fuzzer)
endforeach()
