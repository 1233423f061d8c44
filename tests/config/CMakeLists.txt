# Settings files (tools/config, docs/configuration.md): the format, its
# errors, the shipped example; then the CLI's --config and `config dump`.
fleetmap_add_test(config_settings_file_test SOURCES settings_file_test.cpp LIBS fleetmap::cli_settings)
target_compile_definitions(config_settings_file_test PRIVATE FLEETMAP_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
fleetmap_add_test(config_cli_test SOURCES config_cli_test.cpp LIBS fleetmap::sim nlohmann_json::nlohmann_json)
add_dependencies(config_cli_test fleetmap)
