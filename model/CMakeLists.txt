# stewart::model: kinematics and dynamics of the platform (Eigen only; no I/O, no clock).
add_library(stewart_model src/model.cpp src/dynamics.cpp)
add_library(stewart::model ALIAS stewart_model)
target_include_directories(stewart_model PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
                                                $<INSTALL_INTERFACE:include>)
target_link_libraries(stewart_model PUBLIC Eigen3::Eigen PRIVATE stewart::warnings)
# Every translation unit sees the same Eigen configuration, so tests can forbid heap use with
# Eigen::internal::set_is_malloc_allowed(false); the check costs one branch per allocation.
target_compile_definitions(stewart_model PUBLIC EIGEN_RUNTIME_NO_MALLOC)
stewart_export_sanitizer_link(stewart_model)
