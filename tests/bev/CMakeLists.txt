bipm_add_test(NAME bev
  SOURCES homography_test.cc sampling_map_test.cc sampler_test.cc
  DEPS bipm::bev bipm_testing)
