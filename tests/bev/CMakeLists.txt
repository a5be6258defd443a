bipm_add_test(NAME bev
  SOURCES homography_test.cc sampling_map_test.cc sampler_test.cc calibration_test.cc
          correction_filter_test.cc
  DEPS bipm::bev bipm_testing)
# End to end on a synthetic traversal (needs bipm synth and the bipm executable).
if(TARGET bipm_synth)
  bipm_add_test(NAME bev_ipm
    SOURCES ipm_synth_test.cc
    DEPS bipm::bev bipm::pipeline bipm::robotcar bipm_testing)
  add_dependencies(test_bev_ipm bipm)
endif()
# Label stitching (pairs helper).
bipm_add_test(NAME bev_stitch SOURCES stitch_test.cc label_builder_test.cc exposure_fit_test.cc DEPS bipm::bev bipm_testing)
# Pose refinement of the views on rendered traversals.
if(TARGET bipm_synth)
  bipm_add_test(NAME bev_refine SOURCES view_refine_test.cc synth_pair_geometry_test.cc
    DEPS bipm::bev bipm::pipeline bipm::robotcar bipm_testing)
endif()
