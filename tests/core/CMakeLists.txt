bipm_add_test(NAME core SOURCES files_test.cc DEPS bipm::core bipm_testing)
