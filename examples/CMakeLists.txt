# Example programs. uslc_plant_process: a plant peer for ProcessEnvironment (docs/PROTOCOL.md).
add_executable(uslc_plant_process plant_process.cpp)
target_link_libraries(uslc_plant_process PRIVATE uslc nlohmann_json::nlohmann_json)
target_compile_options(uslc_plant_process PRIVATE -Wall -Wextra -Wpedantic)

# uslc_runtime_loop: a 1 kHz control loop with the runtime's self-tuning PID (docs/RUNTIME.md).
add_executable(uslc_runtime_loop runtime_loop.cpp)
target_link_libraries(uslc_runtime_loop PRIVATE uslc)
target_compile_options(uslc_runtime_loop PRIVATE -Wall -Wextra -Wpedantic)
target_compile_definitions(uslc_runtime_loop PRIVATE USLC_SOURCE_DIR="${PROJECT_SOURCE_DIR}")

# uslc_tune_plant: tune a plant from C++ in 30 lines (also built against the installed package).
add_executable(uslc_tune_plant tune_plant.cpp)
target_link_libraries(uslc_tune_plant PRIVATE uslc)
target_compile_options(uslc_tune_plant PRIVATE -Wall -Wextra -Wpedantic)
