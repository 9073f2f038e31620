# The compute budget (docs/benchmarks.md "Instruction budget"): callgrind counts the tick's, the
# intake's and the plant period's instructions over a fixed workload and check_budget.py holds
# them to compute_budget.json. Not in the sanitizer build: valgrind does not run ASan binaries,
# and their counts would say nothing of the shipped code's.
if(NOT STEWART_SANITIZE)
  add_executable(compute_workload compute_workload.cpp)
  target_link_libraries(compute_workload PRIVATE stewart::sil_rig stewart::warnings)

  find_package(Python3 REQUIRED COMPONENTS Interpreter)
  find_program(STEWART_VALGRIND valgrind)
  if(NOT STEWART_VALGRIND)
    set(STEWART_VALGRIND valgrind)  # check_budget.py says it is missing (skipped; CI fails)
  endif()
  set(_check_budget
      Python3::Interpreter ${CMAKE_CURRENT_SOURCE_DIR}/check_budget.py
      --workload $<TARGET_FILE:compute_workload> --config ${STEWART_CONFIG_DIR}/rig.toml
      --budget ${CMAKE_CURRENT_SOURCE_DIR}/compute_budget.json
      --build "${CMAKE_CXX_COMPILER_ID}-${CMAKE_CXX_COMPILER_VERSION} ${CMAKE_BUILD_TYPE}"
      --valgrind ${STEWART_VALGRIND})
  add_test(NAME compute_budget COMMAND ${_check_budget})
  set_tests_properties(compute_budget PROPERTIES SKIP_RETURN_CODE 77 TIMEOUT 900)
  # The negative control: 50 multiply-adds more per reference evaluation (the tick evaluates it
  # twice: 10 instructions per multiply-add and 36 for the wrapper, +536 per tick, 3.3 % of the
  # default build's 16038, over the 1 % margin) must fail the tick and leave the others within.
  add_test(NAME compute_budget_catches_a_slower_tick
           COMMAND ${_check_budget} --slow-tick 50 --repeat 1)
  set_tests_properties(compute_budget_catches_a_slower_tick PROPERTIES
                       SKIP_RETURN_CODE 77 TIMEOUT 900
                       PASS_REGULAR_EXPRESSION "tick +[0-9.]+ +[0-9.]+ +[0-9.]+  OVER BUDGET"
                       FAIL_REGULAR_EXPRESSION "(intake|plant) .*OVER BUDGET")
  # The worst case: every cycle of the circle, its fault paths and stalls, each within the
  # budget file's worst_case limit of its run's median (docs/compute-budget.md "The worst case").
  add_test(NAME compute_worst_case COMMAND ${_check_budget} --worst-case)
  set_tests_properties(compute_worst_case PROPERTIES SKIP_RETURN_CODE 77 TIMEOUT 900)
endif()
