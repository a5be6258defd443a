bipm_add_test(NAME camera SOURCES camera_test.cc DEPS bipm::camera bipm_testing)
