# stewart-sil: the whole rig in one process (firmware's controller application and plant_sim's
# plant on the in-memory bus, lockstep, simulated time). A tool: it may link both sides.
add_library(stewart_sil_rig src/sil_rig.cpp src/stall_spec.cpp)
add_library(stewart::sil_rig ALIAS stewart_sil_rig)
target_include_directories(stewart_sil_rig PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(stewart_sil_rig PUBLIC stewart::controller_core stewart::plant
                                              stewart::can_transport stewart::faultbridge
                                       PRIVATE stewart::rt stewart::warnings)

add_executable(stewart_sil main.cpp)
add_executable(stewart::sil ALIAS stewart_sil)
set_target_properties(stewart_sil PROPERTIES OUTPUT_NAME stewart-sil)
target_link_libraries(stewart_sil PRIVATE stewart::sil_rig stewart::config stewart::cli
                                          nlohmann_json::nlohmann_json stewart::warnings)
