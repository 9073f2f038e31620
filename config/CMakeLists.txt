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
