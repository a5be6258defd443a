bipm_add_library(NAME bev
  SOURCES calibration.cc rig.cc homography.cc sampling_map.cc sampler.cc stitch.cc label_builder.cc
          exposure_fit.cc photometric_core.cc correction_filter.cc view_refine.cc
  DEPS bipm::robotcar bipm::camera bipm::geometry bipm::core Ceres::ceres TBB::tbb yaml-cpp opencv_core opencv_imgproc
       opencv_imgcodecs)
