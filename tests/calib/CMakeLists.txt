bipm_add_test(NAME calib
  SOURCES photometric_test.cc
  DEPS bipm::calib bipm_testing
  TIMEOUT 300)
