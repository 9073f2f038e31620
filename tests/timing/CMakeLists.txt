# The timing tests' regressions (regress_shim.cpp): an LD_PRELOAD library, never linked into a
# shipped executable, that `stewart-hil timing --inject NAME` preloads into the measured
# controller only. Not in the sanitizer build: ASan must be the first library loaded.
if(NOT STEWART_SANITIZE)
  add_library(stewart_regress SHARED regress_shim.cpp)
  add_library(stewart::regress ALIAS stewart_regress)
  target_link_libraries(stewart_regress PRIVATE ${CMAKE_DL_LIBS} Threads::Threads stewart::warnings)
  set_target_properties(stewart_regress PROPERTIES OUTPUT_NAME stewart-regress
                        LIBRARY_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bin)
endif()
