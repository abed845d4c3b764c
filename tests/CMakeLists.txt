find_package(GTest REQUIRED)
include(GoogleTest)

# One test executable per tests/test_*.cpp file.
file(GLOB USLC_TEST_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/test_*.cpp)
foreach(source ${USLC_TEST_SOURCES})
  get_filename_component(name ${source} NAME_WE)
  add_executable(${name} ${source})
  target_link_libraries(${name} PRIVATE uslc GTest::gtest GTest::gtest_main)
  target_compile_options(${name} PRIVATE -Wall -Wextra -Wpedantic)
  target_compile_definitions(${name} PRIVATE USLC_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
                                             USLC_BINARY_DIR="${PROJECT_BINARY_DIR}")
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 600)
endforeach()

# The process environment's tests drive the example plant peer.
if(TARGET uslc_plant_process)
  target_compile_definitions(test_process_environment PRIVATE USLC_PLANT_PROCESS="$<TARGET_FILE:uslc_plant_process>")
  add_dependencies(test_process_environment uslc_plant_process)
  target_compile_definitions(test_baselines PRIVATE USLC_PLANT_PROCESS="$<TARGET_FILE:uslc_plant_process>")
  add_dependencies(test_baselines uslc_plant_process)
endif()

# The runtime example: learns G1's gains at 1 kHz, verifies and commits them (exit 0).
if(TARGET uslc_runtime_loop)
  add_test(NAME runtime_example COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/runtime/example.sh $<TARGET_FILE:uslc_runtime_loop>)
  set_tests_properties(runtime_example PROPERTIES TIMEOUT 300)
endif()

# Dependencies point one way: no #include from a lower stage to a higher one.
add_test(NAME include_stages COMMAND /usr/bin/python3 ${PROJECT_SOURCE_DIR}/scripts/check-includes ${PROJECT_SOURCE_DIR})

# The CLI is tested end to end by a script driving the built binary. Timeouts fit the
# sanitizer build, about 7 x slower (cli_harden_io: 43 s in Release, over 300 s under ASan).
if(USLC_BUILD_APPS)
  add_test(NAME cli COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/cli/run.sh $<TARGET_FILE:uslc_cli> ${PROJECT_SOURCE_DIR})
  set_tests_properties(cli PROPERTIES TIMEOUT 600)
  add_test(NAME cli_tune COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/cli/tune.sh $<TARGET_FILE:uslc_cli> ${PROJECT_SOURCE_DIR})
  set_tests_properties(cli_tune PROPERTIES TIMEOUT 600)
  if(TARGET uslc_plant_process)
    add_test(NAME cli_plant_process COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/cli/plant_process.sh
             $<TARGET_FILE:uslc_cli> $<TARGET_FILE:uslc_plant_process> ${PROJECT_SOURCE_DIR})
    set_tests_properties(cli_plant_process PROPERTIES TIMEOUT 900)
    add_test(NAME cli_resume COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/cli/resume.sh
             $<TARGET_FILE:uslc_cli> $<TARGET_FILE:uslc_plant_process> ${PROJECT_SOURCE_DIR})
    set_tests_properties(cli_resume PROPERTIES TIMEOUT 900)
    add_test(NAME cli_harden_io COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/cli/harden_io.sh
             $<TARGET_FILE:uslc_cli> $<TARGET_FILE:uslc_plant_process> ${PROJECT_SOURCE_DIR})
    set_tests_properties(cli_harden_io PROPERTIES TIMEOUT 1800)
  endif()
  add_test(NAME cli_hardening COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/cli/hardening.sh $<TARGET_FILE:uslc_cli> ${PROJECT_SOURCE_DIR})
  set_tests_properties(cli_hardening PROPERTIES TIMEOUT 600)
  add_test(NAME cli_reproduce COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/cli/reproduce.sh $<TARGET_FILE:uslc_cli> ${PROJECT_SOURCE_DIR})
  set_tests_properties(cli_reproduce PROPERTIES TIMEOUT 600)
  add_test(NAME cli_plant COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/cli/plant.sh $<TARGET_FILE:uslc_cli> ${PROJECT_SOURCE_DIR})
  set_tests_properties(cli_plant PROPERTIES TIMEOUT 600)
  add_test(NAME cli_version COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/cli/version.sh $<TARGET_FILE:uslc_cli> ${PROJECT_SOURCE_DIR})
  add_test(NAME cli_bench_tuning COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/cli/bench_tuning.sh $<TARGET_FILE:uslc_cli> ${PROJECT_SOURCE_DIR})
  set_tests_properties(cli_bench_tuning PROPERTIES TIMEOUT 600)
  # The tuner's golden file (scripts/golden-tuning): every case's final gains, J and experiments
  # as pinned. Release only: other optimisation levels (and the sanitizer build) may round
  # differently, and the check is a few minutes of tuning in a sanitizer build.
  if(CMAKE_BUILD_TYPE STREQUAL "Release" AND NOT USLC_SANITIZE)
    add_test(NAME golden_tuning COMMAND /usr/bin/python3 ${PROJECT_SOURCE_DIR}/scripts/golden-tuning
             --uslc $<TARGET_FILE:uslc_cli>)
    set_tests_properties(golden_tuning PROPERTIES TIMEOUT 600)
  endif()
  add_test(NAME cli_margins COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/cli/margins.sh $<TARGET_FILE:uslc_cli>)
  add_test(NAME cli_bench_sim COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/cli/bench_sim.sh $<TARGET_FILE:uslc_cli> ${PROJECT_SOURCE_DIR})
  set_tests_properties(cli_bench_sim PROPERTIES TIMEOUT 600)
endif()

# The Python package (tests/python, pytest), against the CLI's results.
if(TARGET uslc_python AND TARGET uslc_cli)
  execute_process(COMMAND ${USLC_PYTHON_EXECUTABLE} -c "import pytest, numpy"
                  RESULT_VARIABLE USLC_NO_PYTEST OUTPUT_QUIET ERROR_QUIET)
  if(USLC_NO_PYTEST)
    message(WARNING "uslc: ${USLC_PYTHON_EXECUTABLE} lacks pytest or numpy (scripts/setup installs them): "
                    "the test 'python' fails until they are installed")
  endif()
  add_test(NAME python COMMAND ${USLC_PYTHON_EXECUTABLE} -m pytest -q -p no:cacheprovider ${CMAKE_CURRENT_SOURCE_DIR}/python)
  set_tests_properties(python PROPERTIES TIMEOUT 600 ENVIRONMENT
    "PYTHONPATH=${PROJECT_BINARY_DIR}/python;USLC_CLI=$<TARGET_FILE:uslc_cli>;USLC_SOURCE_DIR=${PROJECT_SOURCE_DIR}")
endif()

# A consumer project built against the installed package.
add_test(NAME install_consumer
  COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/consumer/run.sh ${PROJECT_BINARY_DIR} ${CMAKE_CURRENT_SOURCE_DIR}/consumer
          ${PROJECT_SOURCE_DIR}/examples $<$<TARGET_EXISTS:uslc_python>:${USLC_PYTHON_EXECUTABLE}>)
set_tests_properties(install_consumer PROPERTIES TIMEOUT 600)

# The fuzz targets (tests/fuzz/targets/, built with libFuzzer by tests/fuzz/run.sh) as plain
# programs replaying their seed corpus and every regression input: fuzz_<target>.
file(GLOB USLC_FUZZ_TARGETS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/fuzz/targets/*.cpp)
foreach(source ${USLC_FUZZ_TARGETS})
  get_filename_component(name ${source} NAME_WE)
  add_executable(fuzz_replay_${name} ${source} ${CMAKE_CURRENT_SOURCE_DIR}/fuzz/replay_main.cpp)
  target_link_libraries(fuzz_replay_${name} PRIVATE uslc)
  target_compile_options(fuzz_replay_${name} PRIVATE -Wall -Wextra -Wpedantic)
  add_test(NAME fuzz_${name} COMMAND fuzz_replay_${name} ${CMAKE_CURRENT_SOURCE_DIR}/fuzz/corpus/${name}
                                     ${CMAKE_CURRENT_SOURCE_DIR}/fuzz/regressions/${name})
  set_tests_properties(fuzz_${name} PROPERTIES TIMEOUT 120)
endforeach()
