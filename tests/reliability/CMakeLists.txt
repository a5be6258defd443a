# Fault injection over whole `bipm` commands on a generated traversal, and the
# input-size limits of the readers. See docs/reliability.md.
bipm_add_test(NAME reliability SOURCES reliability_test.cc
  DEPS bipm::dataset bipm::bev bipm::robotcar bipm::camera bipm::core opencv_imgcodecs bipm_testing
  LABELS reliability TIMEOUT 300
  # Every multi-threaded command (ipm, info, pairs, calibrate, eval) on bad
  # frames, and pairs and eval stopping their workers on a write failure.
  TSAN_FILTER "Faults.CorruptImagesAreSkippedAndCountedByIpmInfoAndPairs:Faults.WriteFailureStopsCleanlyAndARerunCompletes:Faults.CalibrateSkipsBadFramesWithTheirNames:EvalFaults.TruncatedAndZeroBytePairImagesAreSkippedAndCounted:EvalFaults.WriteFailureStopsCleanlyAndARerunCompletes")
add_dependencies(test_reliability bipm)
# The eval faults use the PyTorch fixtures of tests/infer (GTEST_SKIP without
# them). DEPENDS only orders the two when both run: unlike FIXTURES_REQUIRED it
# cannot turn the whole suite into "not run" where torch is missing.
set_tests_properties(reliability PROPERTIES DEPENDS infer_torch_fixtures)
set_property(TEST reliability APPEND PROPERTY ENVIRONMENT
  "BIPM_INFER_FIXTURES=${PROJECT_BINARY_DIR}/tests/infer/torch_fixtures")
