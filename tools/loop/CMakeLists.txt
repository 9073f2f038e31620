# stewart-loop: controller core and plant dynamics in one process over the in-memory bus, lockstep.
add_executable(stewart_loop main.cpp)
add_executable(stewart::loop ALIAS stewart_loop)
set_target_properties(stewart_loop PROPERTIES OUTPUT_NAME stewart-loop)
target_link_libraries(stewart_loop PRIVATE stewart::controller_core stewart::config stewart::can_transport stewart::cli
                      nlohmann_json::nlohmann_json
                                          stewart::warnings)
