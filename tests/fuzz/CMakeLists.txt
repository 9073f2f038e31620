# Fuzz driver of the C++ CAN decoders; ctest runs it for a bounded time and fails below 10^6
# executions (under ASan+UBSan in the asan preset).
add_executable(can_codec_fuzz can_codec_fuzz.cpp)
target_link_libraries(can_codec_fuzz PRIVATE stewart::can_codec stewart::warnings)
add_test(NAME can_codec_fuzz
         COMMAND can_codec_fuzz --corpus ${STEWART_CAN_PROTOCOL_DIR}/fuzz/corpus --seconds 10
                 --min-executions 1000000 --seed 20261213)
set_tests_properties(can_codec_fuzz PROPERTIES TIMEOUT 120)

# Random-sequence fuzz driver of the drive's and the controller's bus state machines; ctest runs
# each for a bounded time with a floor on executions (the 10^7 documented run: docs/reliability.md).
add_executable(bus_state_fuzz bus_state_fuzz.cpp)
target_link_libraries(bus_state_fuzz PRIVATE stewart::drive stewart::sil_rig stewart::config
                                              stewart::warnings)
target_compile_definitions(bus_state_fuzz PRIVATE STEWART_CONFIG_DIR="${STEWART_CONFIG_DIR}")
add_test(NAME bus_state_fuzz_drive
         COMMAND bus_state_fuzz --target drive --seconds 10 --min-executions 1000000
                 --seed 20261216)
add_test(NAME bus_state_fuzz_controller
         COMMAND bus_state_fuzz --target controller --seconds 10 --min-executions 20000
                 --seed 20261216)
set_tests_properties(bus_state_fuzz_drive bus_state_fuzz_controller PROPERTIES TIMEOUT 120)
