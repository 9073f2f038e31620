# C++ unit tests (GoogleTest, run by ctest), the compute budget (callgrind) and benchmarks
# (Google Benchmark).
add_subdirectory(cpp)
add_subdirectory(fuzz)
add_subdirectory(budget)
add_subdirectory(timing)
if(STEWART_BUILD_BENCHMARKS)
  find_package(benchmark REQUIRED)
  add_subdirectory(bench)
endif()

# The dependency rules (cmake/DependencyRules.cmake) refuse a violation, with its path: a
# project that breaks one must fail to configure with that message.
add_test(NAME dependency_rule_refuses_a_violation
         COMMAND ${CMAKE_COMMAND} -S ${CMAKE_CURRENT_SOURCE_DIR}/cmake/dependency_rule
                 -B ${CMAKE_CURRENT_BINARY_DIR}/dependency_rule
                 -DSTEWART_SOURCE_DIR=${CMAKE_SOURCE_DIR})
set_tests_properties(dependency_rule_refuses_a_violation PROPERTIES
                     PASS_REGULAR_EXPRESSION "dependency rule broken: ctrl -> shared -> plant")
