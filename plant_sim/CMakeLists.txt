# plant_sim: the plant. drive/ is one emulated CiA 402 drive's CANopen logic (pure, on the
# transport interface); plant/ the physics, actuators, encoders and scenarios; src/ the process.
add_library(stewart_drive drive/src/power_state_machine.cpp drive/src/object_dictionary.cpp
                          drive/src/drive.cpp drive/src/drive_nmt.cpp drive/src/drive_sdo.cpp
                          drive/src/drive_pdo.cpp drive/src/drive_cia402.cpp)
add_library(stewart::drive ALIAS stewart_drive)
target_include_directories(stewart_drive PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/drive/include)
target_link_libraries(stewart_drive PUBLIC stewart::can_codec PRIVATE stewart::warnings)

add_library(stewart_plant plant/src/plant.cpp plant/src/bus_timing.cpp)
add_library(stewart::plant ALIAS stewart_plant)
target_include_directories(stewart_plant PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/plant/include)
target_link_libraries(stewart_plant PUBLIC stewart::drive stewart::model stewart::config
                      stewart::can_transport PRIVATE stewart::warnings)

add_executable(stewart_plant_main src/main.cpp)
set_target_properties(stewart_plant_main PROPERTIES OUTPUT_NAME stewart-plant)
target_link_libraries(stewart_plant_main PRIVATE stewart::plant stewart::lcm_types stewart::cli
                      nlohmann_json::nlohmann_json
                      stewart::warnings)
