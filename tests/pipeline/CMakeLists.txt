# Tests of lib/pipeline: the stages' runners end to end on synthetic
# traversals (the tests of lower layers that need a traversal on disk also
# write it with pipeline/synth.h).

# `bipm synth`: the traversal on disk, read back by the RobotCar readers.
bipm_add_test(NAME pipeline_synth SOURCES synth_traversal_test.cc
  DEPS bipm::pipeline bipm_testing
  # The whole traversal written with 1 and 2 threads.
  TSAN_FILTER "SynthDeterminism.*")
add_dependencies(test_pipeline_synth bipm)

# `bipm calibrate` on rendered traversals.
bipm_add_test(NAME pipeline_calibrate SOURCES calibrate_test.cc
  DEPS bipm::pipeline bipm_testing
  TIMEOUT 300
  # The parallel residuals and pixel selection through the whole calibrate stage.
  TSAN_FILTER "CalibrateSynth.RecoversTruePlaneOnDaytimeTraversal")
add_dependencies(test_pipeline_calibrate bipm)

# --shard K/N + `bipm merge` (issue 9) of pairs and ipm outputs, without Slurm.
bipm_add_test(NAME shard_merge SOURCES shard_merge_test.cc DEPS bipm::pipeline bipm_testing)
add_dependencies(test_shard_merge bipm)

# `bipm eval` on the PyTorch fixtures of tests/infer (trained generator and
# dataset; GTEST_SKIP without them).
bipm_add_test(NAME pipeline_eval SOURCES eval_test.cc DEPS bipm::pipeline bipm_testing
  TIMEOUT 300)
add_dependencies(test_pipeline_eval bipm)
set_tests_properties(pipeline_eval PROPERTIES FIXTURES_REQUIRED infer_torch)
set_property(TEST pipeline_eval APPEND PROPERTY ENVIRONMENT
  "BIPM_INFER_FIXTURES=${PROJECT_BINARY_DIR}/tests/infer/torch_fixtures")

# The stages' option lists (core/option_fields.h): every field drives the
# digest, the YAML and Validate from its one definition.
bipm_add_test(NAME pipeline_options SOURCES stage_options_test.cc DEPS bipm::pipeline bipm_testing)

# `bipm pairs` (pairs helper): unit tests, and end to end on synthetic traversals.
bipm_add_test(NAME pairs_units SOURCES pairs_units_test.cc DEPS bipm::pipeline bipm_testing)
bipm_add_test(NAME pairs SOURCES pairs_test.cc DEPS bipm::pipeline bipm_testing
  # The pipeline and frame cache with 1 and 2 workers, robust policy.
  TSAN_FILTER "PairsSynthTest.ThreadsOneAndTwoGiveIdenticalBytes")
add_dependencies(test_pairs bipm)
# The random-traffic object targets (about 30 s in a release build) run as
# their own test, and not under the sanitizers: there they would cost about
# 9 minutes, for code paths the other pairs tests already cover.
if(NOT BIPM_TSAN)
  set_property(TEST pairs APPEND PROPERTY ENVIRONMENT "GTEST_FILTER=-*RandomTraffic*")
endif()
if(NOT (BIPM_SANITIZE OR BIPM_TSAN))
  add_test(NAME pairs_traffic COMMAND test_pairs --gtest_filter=*RandomTraffic*)
  set_tests_properties(pairs_traffic PROPERTIES TIMEOUT 600
    ENVIRONMENT "BIPM_EXE=$<TARGET_FILE:bipm>;BIPM_SHARED_DIR=${PROJECT_SOURCE_DIR}/../shared")
endif()
