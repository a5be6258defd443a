bipm_add_test(NAME calib
  SOURCES photometric_test.cc calibrate_test.cc
  DEPS bipm::calib bipm::synth bipm::dataset bipm_testing
  TIMEOUT 300)
add_dependencies(test_calib bipm)
