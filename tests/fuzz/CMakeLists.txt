# Fuzz drivers of the C++ CAN decoders and of the bus state machines. ctest runs each for a fixed,
# seeded number of executions (the same inputs on every machine; under ASan+UBSan in the asan
# preset), never for a time: a slow or loaded machine takes longer, it does not test less.
# Counts (what the 10 s floors used to demand; the 10^7 documented runs: docs/reliability.md):
#   can_codec_fuzz 10^6, bus_state_fuzz_drive 10^6, bus_state_fuzz_controller 2*10^4.
# The CI's ASan build runs the controller at about 1 500 executions/s (15 265 in 10 s), so its
# 2*10^4 take about 13 s there; the TIMEOUT (300 s) is only the guard against a hang, over 20x that.
add_executable(can_codec_fuzz can_codec_fuzz.cpp)
target_link_libraries(can_codec_fuzz PRIVATE stewart::can_codec stewart::warnings)
add_test(NAME can_codec_fuzz
         COMMAND can_codec_fuzz --corpus ${STEWART_CAN_PROTOCOL_DIR}/fuzz/corpus
                 --executions 1000000 --min-executions 1000000 --seed 20261213)

add_executable(bus_state_fuzz bus_state_fuzz.cpp)
target_link_libraries(bus_state_fuzz PRIVATE stewart::drive stewart::sil_rig stewart::config
                                              stewart::warnings)
target_compile_definitions(bus_state_fuzz PRIVATE STEWART_CONFIG_DIR="${STEWART_CONFIG_DIR}")
add_test(NAME bus_state_fuzz_drive
         COMMAND bus_state_fuzz --target drive --executions 1000000 --min-executions 1000000
                 --seed 20261216)
add_test(NAME bus_state_fuzz_controller
         COMMAND bus_state_fuzz --target controller --executions 20000 --min-executions 20000
                 --seed 20261216)
set_tests_properties(can_codec_fuzz bus_state_fuzz_drive bus_state_fuzz_controller
                     PROPERTIES TIMEOUT 300)
