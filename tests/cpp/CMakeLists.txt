include(GoogleTest)
add_executable(model_test model_test.cpp config_test.cpp test_util.hpp)
target_link_libraries(model_test PRIVATE stewart::model stewart::config GTest::gtest_main
                                         stewart::warnings)
target_compile_definitions(model_test PRIVATE STEWART_CONFIG_DIR="${STEWART_CONFIG_DIR}")
gtest_discover_tests(model_test DISCOVERY_TIMEOUT 60)

find_package(nlohmann_json 3 REQUIRED)
add_executable(can_protocol_test can/vectors_test.cpp can/codec_test.cpp can/memory_bus_test.cpp
                                 can/socketcan_test.cpp)
target_link_libraries(can_protocol_test PRIVATE stewart::can_transport nlohmann_json::nlohmann_json
                                                GTest::gtest_main stewart::warnings)
target_compile_definitions(can_protocol_test PRIVATE
                           STEWART_CAN_PROTOCOL_DIR="${STEWART_CAN_PROTOCOL_DIR}")
gtest_discover_tests(can_protocol_test DISCOVERY_TIMEOUT 60)

# HIL tier only (tests/python/test_hil_transport.py runs it where vcan0 exists); not in ctest.
add_executable(socketcan_vcan_test can/socketcan_vcan_test.cpp)
target_link_libraries(socketcan_vcan_test PRIVATE stewart::can_transport GTest::gtest_main
                                                  stewart::warnings)

add_executable(lcm_types_test can/lcm_types_test.cpp)
target_link_libraries(lcm_types_test PRIVATE stewart::lcm_types GTest::gtest_main stewart::warnings)
gtest_discover_tests(lcm_types_test DISCOVERY_TIMEOUT 60)

add_executable(control_test control_test.cpp)
target_link_libraries(control_test PRIVATE stewart::control stewart::config GTest::gtest_main
                                           stewart::warnings)
target_compile_definitions(control_test PRIVATE STEWART_CONFIG_DIR="${STEWART_CONFIG_DIR}")
gtest_discover_tests(control_test DISCOVERY_TIMEOUT 60)

add_executable(drive_test drive_test.cpp)
target_link_libraries(drive_test PRIVATE stewart::drive GTest::gtest_main stewart::warnings)
gtest_discover_tests(drive_test DISCOVERY_TIMEOUT 60)

add_executable(drive_device_test drive_device_test.cpp)
target_link_libraries(drive_device_test PRIVATE stewart::drive stewart::can_transport
                                                GTest::gtest_main stewart::warnings)
gtest_discover_tests(drive_device_test DISCOVERY_TIMEOUT 60)

add_executable(plant_test plant_test.cpp)
target_link_libraries(plant_test PRIVATE stewart::plant stewart::control GTest::gtest_main
                                         stewart::warnings)
target_compile_definitions(plant_test PRIVATE STEWART_CONFIG_DIR="${STEWART_CONFIG_DIR}")
gtest_discover_tests(plant_test DISCOVERY_TIMEOUT 60)

# The master core against the plant's drives: only tests link both sides.
add_executable(master_test master_test.cpp)
target_link_libraries(master_test PRIVATE stewart::master stewart::drive stewart::can_transport
                                          GTest::gtest_main stewart::warnings)
gtest_discover_tests(master_test DISCOVERY_TIMEOUT 60)

# The controller's TPDO1 intake alone: its frames are made up, not sent by drives.
add_executable(tpdo_intake_test tpdo_intake_test.cpp)
target_link_libraries(tpdo_intake_test PRIVATE stewart::controller_core GTest::gtest_main
                                               stewart::warnings)
gtest_discover_tests(tpdo_intake_test DISCOVERY_TIMEOUT 60)

add_executable(supervisor_test supervisor_test.cpp)
target_link_libraries(supervisor_test PRIVATE stewart::control GTest::gtest_main stewart::warnings)
gtest_discover_tests(supervisor_test DISCOVERY_TIMEOUT 60)

add_executable(rt_test rt_test.cpp)
target_link_libraries(rt_test PRIVATE stewart::rt stewart::alloc_counter GTest::gtest_main
                                      stewart::warnings)
gtest_discover_tests(rt_test DISCOVERY_TIMEOUT 60)

# The controller application against the plant (stewart::sil_rig links both sides; a test may).
add_executable(controller_test controller_test.cpp)
target_link_libraries(controller_test PRIVATE stewart::sil_rig GTest::gtest_main stewart::warnings)
target_compile_definitions(controller_test PRIVATE STEWART_CONFIG_DIR="${STEWART_CONFIG_DIR}")
gtest_discover_tests(controller_test DISCOVERY_TIMEOUT 60)

# The fault bridge's rules between the SIL's controller and plant.
add_executable(sil_faults_test sil_faults_test.cpp)
target_link_libraries(sil_faults_test PRIVATE stewart::sil_rig GTest::gtest_main stewart::warnings)
target_compile_definitions(sil_faults_test PRIVATE STEWART_CONFIG_DIR="${STEWART_CONFIG_DIR}")
gtest_discover_tests(sil_faults_test DISCOVERY_TIMEOUT 60)

add_executable(can2lcm_test can2lcm_test.cpp)
target_link_libraries(can2lcm_test PRIVATE stewart::can2lcm GTest::gtest_main stewart::warnings)
gtest_discover_tests(can2lcm_test DISCOVERY_TIMEOUT 60)

add_executable(faultbridge_test faultbridge_test.cpp)
target_link_libraries(faultbridge_test PRIVATE stewart::faultbridge stewart::can_transport
                                               GTest::gtest_main stewart::warnings)
gtest_discover_tests(faultbridge_test DISCOVERY_TIMEOUT 60)
