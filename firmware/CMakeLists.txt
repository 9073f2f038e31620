# firmware: the controller. core/ is portable (control law, gains, observer, trajectories,
# supervisor, CANopen master; time is passed in, never read); linux/ the process's helpers.
add_library(stewart_control core/src/gains.cpp core/src/riccati.cpp core/src/observer.cpp core/src/trajectory.cpp
                            core/src/ctc.cpp core/src/supervisor.cpp)
add_library(stewart::control ALIAS stewart_control)
target_include_directories(stewart_control PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/core/include>
                                         $<INSTALL_INTERFACE:include>)
target_link_libraries(stewart_control PUBLIC stewart::model PRIVATE stewart::warnings)

add_executable(stewart_care core/tools/care_main.cpp)
add_executable(stewart::care ALIAS stewart_care)
set_target_properties(stewart_care PROPERTIES OUTPUT_NAME stewart-care)
target_link_libraries(stewart_care PRIVATE stewart::control stewart::cli nlohmann_json::nlohmann_json
                                           stewart::warnings)

# The CANopen master of the six drives (portable; on the transport interface).
add_library(stewart_master core/src/master.cpp core/src/master_nmt.cpp core/src/master_sdo.cpp
                           core/src/master_pdo.cpp)
add_library(stewart::master ALIAS stewart_master)
target_include_directories(stewart_master PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/core/include>
                                         $<INSTALL_INTERFACE:include>)
target_link_libraries(stewart_master PUBLIC stewart::can_codec PRIVATE stewart::warnings)

# The Linux side of the controller: real-time set-up, the telemetry ring, the allocation
# counter (an OBJECT library: its operator new must be linked into the executable).
add_library(stewart_rt linux/src/realtime.cpp linux/src/clocks.cpp)
add_library(stewart::rt ALIAS stewart_rt)
target_include_directories(stewart_rt PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/linux/include)
target_link_libraries(stewart_rt PUBLIC stewart::control stewart::cli PRIVATE stewart::warnings)
add_library(stewart_alloc_counter OBJECT linux/src/alloc_counter.cpp)
add_library(stewart::alloc_counter ALIAS stewart_alloc_counter)
target_include_directories(stewart_alloc_counter PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/linux/include)
target_link_libraries(stewart_alloc_counter PRIVATE stewart::warnings)

# The controller application (portable): master + TPDO intake + enable sequence + CTC +
# supervisor, per cycle.
# stewart-controller (linux/) and stewart-sil (tools/sil) both run it.
add_library(stewart_controller_core core/src/controller.cpp core/src/tpdo_intake.cpp core/src/run_io.cpp)
add_library(stewart::controller_core ALIAS stewart_controller_core)
target_include_directories(stewart_controller_core PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/core/include>
                                         $<INSTALL_INTERFACE:include>)
target_link_libraries(stewart_controller_core PUBLIC stewart::master stewart::control stewart::config
                                              PRIVATE stewart::warnings)

# stewart-controller: the process (SocketCAN, clocks, real-time set-up, telemetry thread, LCM).
find_package(Threads REQUIRED)
add_executable(stewart_controller_main linux/src/controller_main.cpp linux/src/telemetry_writer.cpp)
add_executable(stewart::controller ALIAS stewart_controller_main)
set_target_properties(stewart_controller_main PROPERTIES OUTPUT_NAME stewart-controller)
target_include_directories(stewart_controller_main PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/linux/include)
target_link_libraries(stewart_controller_main PRIVATE stewart::controller_core stewart::rt stewart::alloc_counter stewart::cli
                      nlohmann_json::nlohmann_json
                      stewart::can_transport stewart::lcm_types Threads::Threads stewart::warnings)
