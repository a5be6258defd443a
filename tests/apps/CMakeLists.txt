bipm_add_test(NAME cli SOURCES cli_test.cc DEPS bipm::core bipm_testing)
add_dependencies(test_cli bipm)

# apps/bipm/option_cli.h: field lists bound to CLI11.
bipm_add_test(NAME option_cli SOURCES option_cli_test.cc DEPS bipm::core CLI11::CLI11)
target_include_directories(test_option_cli PRIVATE ${PROJECT_SOURCE_DIR}/apps/bipm)
