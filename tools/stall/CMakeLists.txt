# stewart-stall: the timing tests' negative control (a higher-priority SCHED_FIFO CPU hog).
add_executable(stewart_stall main.cpp)
add_executable(stewart::stall ALIAS stewart_stall)
set_target_properties(stewart_stall PROPERTIES OUTPUT_NAME stewart-stall)
target_link_libraries(stewart_stall PRIVATE stewart::cli stewart::warnings)
