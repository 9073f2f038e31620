# stewart-model: the model as a command that prints JSON (and CSV for simulate).
add_executable(stewart_model_cli main.cpp)
add_executable(stewart::model_cli ALIAS stewart_model_cli)
set_target_properties(stewart_model_cli PROPERTIES OUTPUT_NAME stewart-model)
target_link_libraries(stewart_model_cli PRIVATE stewart::model stewart::config stewart::cli
                                                nlohmann_json::nlohmann_json stewart::warnings)
