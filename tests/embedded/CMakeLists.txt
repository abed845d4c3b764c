# The runtime alone, for cross builds: header-only, -fno-exceptions -fno-rtti, no uslc library.
#   arm-linux-gnueabihf (toolchain cmake/toolchains/arm-linux-gnueabihf.cmake): the self test,
#     run under qemu-arm by ctest.
#   arm-none-eabi (cmake/toolchains/arm-none-eabi.cmake): the Cortex-M4F firmware image, whose
#     size docs/RUNTIME.md reports.
#   host (no toolchain): the self test and the tick-cost program for callgrind.
cmake_minimum_required(VERSION 3.25)
project(uslc_runtime_embedded LANGUAGES CXX)
set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()
set(CMAKE_CXX_FLAGS_RELEASE "-O2")
get_filename_component(USLC_ROOT ${CMAKE_CURRENT_SOURCE_DIR}/../.. ABSOLUTE)
set(USLC_POLICY_MODEL ${USLC_ROOT}/models/uslc-policy.json CACHE FILEPATH "policy model to embed")
set(USLC_RUNTIME_SCALAR float CACHE STRING "runtime precision: float or double")

find_package(Python3 REQUIRED COMPONENTS Interpreter)
set(policy_header ${CMAKE_BINARY_DIR}/generated/uslc_policy_data.hpp)
add_custom_command(OUTPUT ${policy_header}
  COMMAND Python3::Interpreter ${USLC_ROOT}/scripts/export-policy-header ${USLC_POLICY_MODEL} ${policy_header}
  DEPENDS ${USLC_POLICY_MODEL} ${USLC_ROOT}/scripts/export-policy-header
  COMMENT "policy header from ${USLC_POLICY_MODEL}")
add_custom_target(policy_header DEPENDS ${policy_header})

function(runtime_program name source)
  add_executable(${name} ${source})
  add_dependencies(${name} policy_header)
  target_include_directories(${name} PRIVATE ${USLC_ROOT}/include ${CMAKE_BINARY_DIR}/generated
                                             ${CMAKE_CURRENT_SOURCE_DIR})
  target_compile_options(${name} PRIVATE -fno-exceptions -fno-rtti -Wall -Wextra -Wpedantic -Werror)
  target_compile_definitions(${name} PRIVATE USLC_RUNTIME_SCALAR=${USLC_RUNTIME_SCALAR})
endfunction()

if(CMAKE_SYSTEM_NAME STREQUAL "Generic")
  runtime_program(uslc_runtime_firmware firmware.cpp)
  target_link_options(uslc_runtime_firmware PRIVATE -Wl,-Map=uslc_runtime_firmware.map)
  add_custom_command(TARGET uslc_runtime_firmware POST_BUILD
    COMMAND arm-none-eabi-size $<TARGET_FILE:uslc_runtime_firmware>)
else()
  runtime_program(uslc_runtime_selftest runtime_selftest.cpp)
  runtime_program(uslc_runtime_tick_cost tick_cost.cpp)
  enable_testing()
  add_test(NAME runtime_selftest COMMAND uslc_runtime_selftest)
endif()
