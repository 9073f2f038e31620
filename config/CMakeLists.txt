# stewart::config: the rig's TOML files parsed once into typed structs (docs/config.md).
add_library(stewart_config loader/src/config.cpp)
add_library(stewart::config ALIAS stewart_config)
target_include_directories(stewart_config PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/loader/include>
                                                 $<INSTALL_INTERFACE:include>)
target_link_libraries(stewart_config PUBLIC stewart::model PRIVATE tomlplusplus::tomlplusplus
                                                                   stewart::warnings)
# Where the shipped rig files live, for commands that default to them (an installed prefix's
# share/stewart_hil/config comes first: config::shippedConfigFile).
set(STEWART_CONFIG_DIR ${CMAKE_CURRENT_SOURCE_DIR} CACHE PATH "Directory of the default rig files")
target_compile_definitions(stewart_config PRIVATE STEWART_CONFIG_SOURCE_DIR="${STEWART_CONFIG_DIR}")

# stewart::cli: the executables' shared command-line conventions on CLI11 (header only; below
# firmware, plant_sim and tools, depending on nothing of the project).
add_library(stewart_cli INTERFACE)
add_library(stewart::cli ALIAS stewart_cli)
target_include_directories(stewart_cli INTERFACE ${CMAKE_CURRENT_SOURCE_DIR}/cli/include)
target_link_libraries(stewart_cli INTERFACE CLI11::CLI11)
target_compile_definitions(stewart_cli INTERFACE STEWART_HIL_VERSION="${PROJECT_VERSION}")
