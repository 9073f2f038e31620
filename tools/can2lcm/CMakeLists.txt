# stewart-can2lcm: every CAN frame of an interface, with its kernel timestamp, on LCM (batched).
add_library(stewart_can2lcm src/batcher.cpp)
add_library(stewart::can2lcm ALIAS stewart_can2lcm)
target_include_directories(stewart_can2lcm PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(stewart_can2lcm PUBLIC stewart::can_codec stewart::lcm_types
                                      PRIVATE stewart::warnings)

find_package(Threads REQUIRED)
add_executable(stewart_can2lcm_main main.cpp)
add_executable(stewart::can2lcm_main ALIAS stewart_can2lcm_main)
set_target_properties(stewart_can2lcm_main PROPERTIES OUTPUT_NAME stewart-can2lcm)
target_link_libraries(stewart_can2lcm_main PRIVATE stewart::can2lcm stewart::can_transport stewart::rt stewart::cli
                                                   nlohmann_json::nlohmann_json
                                                   Threads::Threads stewart::warnings)
