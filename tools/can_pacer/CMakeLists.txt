# stewart-can-pacer: paces numbered CAN frames in fixed-rate cycles (HIL smoke test sender).
add_executable(stewart_can_pacer main.cpp)
add_executable(stewart::can_pacer ALIAS stewart_can_pacer)
set_target_properties(stewart_can_pacer PROPERTIES OUTPUT_NAME stewart-can-pacer)
target_link_libraries(stewart_can_pacer PRIVATE stewart::cli stewart::warnings)
