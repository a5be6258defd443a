# Tests of lib/dataset. Append new test sources to this list.
set(BIPM_DATASET_TEST_SOURCES
  manifest_select_test.cc
  manifest_check_test.cc
  pairs_records_test.cc
)
bipm_add_test(NAME dataset SOURCES ${BIPM_DATASET_TEST_SOURCES} DEPS bipm::dataset bipm_testing)
add_dependencies(test_dataset bipm)
