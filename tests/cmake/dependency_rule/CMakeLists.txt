# A project that breaks a dependency rule on purpose (tests/CMakeLists.txt configures it and
# expects the refusal): "ctrl" reaches "plant" through "shared".
cmake_minimum_required(VERSION 3.25)
project(dependency_rule_violation LANGUAGES NONE)
include(${STEWART_SOURCE_DIR}/cmake/DependencyRules.cmake)
add_library(plant INTERFACE)
add_library(shared INTERFACE)
target_link_libraries(shared INTERFACE plant)
add_library(ctrl INTERFACE)
target_link_libraries(ctrl INTERFACE shared)
stewart_forbid_links(TARGETS ctrl FORBIDDEN plant REASON "the test's rule")
