# stewart-faultbridge: joins two CAN interfaces and applies a fault rules file (docs/fault-bridge.md).
add_library(stewart_faultbridge src/bridge.cpp src/summary.cpp)
add_library(stewart::faultbridge ALIAS stewart_faultbridge)
target_include_directories(stewart_faultbridge PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(stewart_faultbridge PUBLIC stewart::can_codec stewart::config nlohmann_json::nlohmann_json
                                          PRIVATE stewart::warnings)

add_executable(stewart_faultbridge_main main.cpp)
add_executable(stewart::faultbridge_main ALIAS stewart_faultbridge_main)
set_target_properties(stewart_faultbridge_main PROPERTIES OUTPUT_NAME stewart-faultbridge)
target_link_libraries(stewart_faultbridge_main PRIVATE stewart::faultbridge stewart::can_transport stewart::cli
                                                       nlohmann_json::nlohmann_json
                                                       stewart::lcm_types stewart::warnings)
