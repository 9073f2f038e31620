# A tiny project built against an installed stewart_hil (tests/python/test_install.py): it
# finds the package, links stewart::model, stewart::config and stewart::can_protocol, and
# prints the home leg lengths and one encoded RPDO1.
cmake_minimum_required(VERSION 3.25)
project(stewart_consumer LANGUAGES CXX)
set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
find_package(stewart_hil 0.1 REQUIRED)
add_executable(consumer main.cpp)
target_link_libraries(consumer PRIVATE stewart::model stewart::config stewart::can_protocol)
target_compile_definitions(consumer PRIVATE STEWART_DATA_DIR="${stewart_hil_DATA_DIR}")
