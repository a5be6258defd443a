bipm_add_library(NAME infer
  SOURCES spatial_transform.cc generator.cc eval_metrics.cc
  DEPS bipm::core opencv_core opencv_imgproc opencv_imgcodecs opencv_dnn TBB::tbb yaml-cpp)
