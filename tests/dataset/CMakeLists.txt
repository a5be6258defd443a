# Tests of lib/dataset. Append new test sources to this list.
set(BIPM_DATASET_TEST_SOURCES
  manifest_select_test.cc
  manifest_check_test.cc
)
bipm_add_test(NAME dataset SOURCES ${BIPM_DATASET_TEST_SOURCES} DEPS bipm::dataset bipm_testing)
add_dependencies(test_dataset bipm)
# `bipm pairs` (pairs helper): unit tests, and end to end on synthetic traversals.
bipm_add_test(NAME pairs_units SOURCES pairs_units_test.cc DEPS bipm::dataset bipm_testing)
bipm_add_test(NAME pairs SOURCES pairs_test.cc DEPS bipm::dataset bipm::pipeline bipm_testing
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
