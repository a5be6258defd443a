bipm_add_test(NAME cli SOURCES cli_test.cc DEPS bipm::core bipm_testing)
add_dependencies(test_cli bipm)
