# stewart-hil: hardware-in-the-loop rig for a Stewart-Gough platform (controller, plant, CAN).
cmake_minimum_required(VERSION 3.25)
project(stewart_hil VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
set(CMAKE_RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bin)

# Warnings as errors in CI (CI=true in the environment at configure time) or on request.
if("$ENV{CI}" STREQUAL "true")
  set(_werror_default ON)
else()
  set(_werror_default OFF)
endif()
option(STEWART_WERROR "Treat compiler warnings as errors" ${_werror_default})
option(STEWART_SANITIZE "Build with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)
option(STEWART_BUILD_TESTS "Build the tests" ON)
option(STEWART_BUILD_BENCHMARKS "Build the Google Benchmark programs" ON)

add_library(stewart_warnings INTERFACE)
target_compile_options(stewart_warnings INTERFACE -Wall -Wextra -Wpedantic -Wshadow
                                                  -Wnon-virtual-dtor -Wconversion -Wno-sign-conversion)
if(STEWART_WERROR)
  target_compile_options(stewart_warnings INTERFACE -Werror)
endif()
add_library(stewart::warnings ALIAS stewart_warnings)

if(STEWART_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=all)
  add_link_options(-fsanitize=address,undefined)
endif()
# A sanitized build's installed static libraries need the sanitizer runtimes in a consumer's
# link too: carried by stewart::model and stewart::can_codec, one of which every installed library links.
function(stewart_export_sanitizer_link target)
  if(STEWART_SANITIZE)
    target_link_options(${target} INTERFACE $<INSTALL_INTERFACE:-fsanitize=address,undefined>)
  endif()
endfunction()

find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(tomlplusplus REQUIRED)
find_package(CLI11 2.1 CONFIG REQUIRED)
find_package(nlohmann_json 3 REQUIRED)

add_subdirectory(model)
add_subdirectory(config)
add_subdirectory(can_protocol)
add_subdirectory(firmware)
add_subdirectory(plant_sim)
add_subdirectory(tools)

# docs/architecture.md: the controller never links the plant, the plant never links the
# controller (only tools such as stewart-sil and the tests may link both).
include(cmake/DependencyRules.cmake)
stewart_forbid_links(TARGETS stewart_control stewart_master stewart_controller_core stewart_controller_main stewart_rt stewart_alloc_counter
                     FORBIDDEN stewart_drive stewart_plant stewart_plant_main
                     REASON "firmware must never link plant_sim")
stewart_forbid_links(TARGETS stewart_drive stewart_plant stewart_plant_main
                     FORBIDDEN stewart_control stewart_master stewart_controller_core stewart_rt
                     REASON "plant_sim must never link firmware")
# The lowest layer: the wire contract, its tools and the CLI conventions know no model, no rig
# file, and neither side of the bus.
stewart_forbid_links(TARGETS stewart_can_codec stewart_can_transport stewart_cli stewart_busload
                             stewart_can_codec_cli stewart_lcm_info
                     FORBIDDEN stewart_model stewart_config stewart_control stewart_master
                               stewart_controller_core stewart_rt stewart_drive stewart_plant
                     REASON "can_protocol is the lowest layer")

# `rig`: every executable the rig and its tools run, without the tests and benchmarks (what
# `./hil demo` and `./hil run` build; `./hil test` builds everything).
function(_stewart_executables dir out_var)
  get_property(targets DIRECTORY ${dir} PROPERTY BUILDSYSTEM_TARGETS)
  get_property(subdirs DIRECTORY ${dir} PROPERTY SUBDIRECTORIES)
  set(found ${${out_var}})
  foreach(t IN LISTS targets)
    get_target_property(type ${t} TYPE)
    if(type STREQUAL "EXECUTABLE")
      list(APPEND found ${t})
    endif()
  endforeach()
  foreach(d IN LISTS subdirs)
    _stewart_executables(${d} found)
  endforeach()
  set(${out_var} ${found} PARENT_SCOPE)
endfunction()
set(_stewart_rig_executables "")
foreach(dir model config can_protocol firmware plant_sim tools)
  _stewart_executables(${CMAKE_CURRENT_SOURCE_DIR}/${dir} _stewart_rig_executables)
endforeach()
add_custom_target(rig DEPENDS ${_stewart_rig_executables})
# In the sanitizer build the executables' own sources (main(), its flags on CLI11's inline code,
# the process around the libraries) are compiled at -O0: still instrumented, with exact line
# numbers, in two thirds of the compile time of -O1 (stewart-sil's main(): 21.6 s at -O1, 14.6 s
# at -O0, docs/benchmarks.md). The libraries they call, where the cycles run, stay at the preset's -O1,
# and so do the two tools whose main() computes itself (stewart-loop's cycles, stewart-model's
# figures: the unit tests run them for minutes).
if(STEWART_SANITIZE)
  set(_stewart_o0_executables ${_stewart_rig_executables})
  list(REMOVE_ITEM _stewart_o0_executables stewart_loop stewart_model_cli)
  foreach(t IN LISTS _stewart_o0_executables)
    target_compile_options(${t} PRIVATE -O0)
  endforeach()
endif()
# `demo`: only what `./hil demo` runs (the model CLI for the home figures and the rig's four
# processes; lcm-logger comes from the lcm package).
add_custom_target(demo DEPENDS stewart_model_cli stewart_controller_main stewart_plant_main
                               stewart_can2lcm_main stewart_lcm_python)

include(cmake/Install.cmake)

if(STEWART_BUILD_TESTS)
  enable_testing()
  find_package(GTest REQUIRED)
  add_subdirectory(tests)
endif()
