bipm_add_test(NAME calib
  SOURCES photometric_test.cc
  DEPS bipm::calib bipm_testing
  TIMEOUT 300
  # The parallel residuals and pixel selection on the solver alone (the whole
  # calibrate stage: tests/pipeline).
  TSAN_FILTER "AlignRoadPlane.RecoversPlaneFromPerturbedStart")
