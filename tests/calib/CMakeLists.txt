bipm_add_test(NAME calib
  SOURCES photometric_test.cc calibrate_test.cc
  DEPS bipm::calib bipm::pipeline bipm::dataset bipm_testing
  TIMEOUT 300
  # The parallel residuals and pixel selection, once on the solver alone and
  # once through the whole calibrate stage.
  TSAN_FILTER "AlignRoadPlane.RecoversPlaneFromPerturbedStart:CalibrateSynth.RecoversTruePlaneOnDaytimeTraversal")
add_dependencies(test_calib bipm)
