# `cmake --install`: the libraries other projects build on (model, config, can_protocol, the
# controller core), their headers, the wire contract's files (DBC, EDS, LCM types, spec), the
# shipped rig files and the rig's executables, with a package config, so that a consumer does
#   find_package(stewart_hil 0.1 REQUIRED)
#   target_link_libraries(app PRIVATE stewart::model stewart::can_protocol)
include(GNUInstallDirs)
include(CMakePackageConfigHelpers)

# stewart::can_protocol: the codec and both transports, one name for a consumer.
add_library(stewart_can_protocol INTERFACE)
target_link_libraries(stewart_can_protocol INTERFACE stewart::can_codec stewart::can_transport)
add_library(stewart::can_protocol ALIAS stewart_can_protocol)

set(_stewart_installed_libs
    stewart_model:model stewart_config:config stewart_can_codec:can_codec
    stewart_can_transport:can_transport stewart_can_protocol:can_protocol
    stewart_control:control stewart_master:master stewart_controller_core:controller_core
    stewart_warnings:warnings)
set(_targets "")
foreach(pair IN LISTS _stewart_installed_libs)
  string(REPLACE ":" ";" pair ${pair})
  list(GET pair 0 target)
  list(GET pair 1 export_name)
  set_target_properties(${target} PROPERTIES EXPORT_NAME ${export_name})
  list(APPEND _targets ${target})
endforeach()
# stewart_warnings is only a PRIVATE dependency (its flags are not exported with it), but a
# static library's private targets must be in the export set too.
install(TARGETS ${_targets} EXPORT stewart_hilTargets
        ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR}
        LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR}
        INCLUDES DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
foreach(dir model/include config/loader/include can_protocol/include firmware/core/include)
  install(DIRECTORY ${PROJECT_SOURCE_DIR}/${dir}/ DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}
          FILES_MATCHING PATTERN "*.hpp")
endforeach()

set(_share ${CMAKE_INSTALL_DATADIR}/stewart_hil)
install(FILES ${PROJECT_SOURCE_DIR}/can_protocol/stewart.dbc ${PROJECT_SOURCE_DIR}/can_protocol/drive.eds
              ${PROJECT_SOURCE_DIR}/can_protocol/spec.md
        DESTINATION ${_share}/can_protocol)
install(DIRECTORY ${PROJECT_SOURCE_DIR}/can_protocol/lcm/ DESTINATION ${_share}/can_protocol/lcm
        FILES_MATCHING PATTERN "*.lcm")
# The rig files: config::shippedConfigFile finds them here from <prefix>/bin.
install(DIRECTORY ${PROJECT_SOURCE_DIR}/config/ DESTINATION ${_share}/config
        FILES_MATCHING PATTERN "*.toml")

# The executables (the same set as the `rig` target). They find their libraries inside the
# prefix, wherever it is moved: RUNPATH $ORIGIN/../lib. liblcm from the lcm wheel (the build's
# .venv) is installed with them; one from the system (liblcm-dev) stays where it is.
file(RELATIVE_PATH _bin_to_lib ${CMAKE_INSTALL_FULL_BINDIR} ${CMAKE_INSTALL_FULL_LIBDIR})
set_target_properties(${_stewart_rig_executables} PROPERTIES INSTALL_RPATH "$ORIGIN/${_bin_to_lib}")
install(TARGETS ${_stewart_rig_executables} RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
if(STEWART_LCM_LIB_DIR AND NOT STEWART_LCM_LIB_DIR MATCHES "^(/usr)?/lib")
  file(GLOB _lcm_shared ${STEWART_LCM_LIB_DIR}/liblcm.so*)
  install(FILES ${_lcm_shared} DESTINATION ${CMAKE_INSTALL_LIBDIR})
endif()

set(_cmake_dir ${CMAKE_INSTALL_LIBDIR}/cmake/stewart_hil)
set(STEWART_DATA_DIR ${_share})
install(EXPORT stewart_hilTargets NAMESPACE stewart:: DESTINATION ${_cmake_dir})
configure_package_config_file(${PROJECT_SOURCE_DIR}/cmake/stewart_hilConfig.cmake.in
                              ${PROJECT_BINARY_DIR}/stewart_hilConfig.cmake
                              INSTALL_DESTINATION ${_cmake_dir} PATH_VARS STEWART_DATA_DIR)
write_basic_package_version_file(${PROJECT_BINARY_DIR}/stewart_hilConfigVersion.cmake
                                 COMPATIBILITY SameMinorVersion)
install(FILES ${PROJECT_BINARY_DIR}/stewart_hilConfig.cmake
              ${PROJECT_BINARY_DIR}/stewart_hilConfigVersion.cmake
        DESTINATION ${_cmake_dir})
