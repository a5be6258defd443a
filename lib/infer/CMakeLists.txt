bipm_add_library(NAME infer
  SOURCES spatial_transform.cc generator.cc eval_metrics.cc eval_report.cc eval_results.cc
          eval_shards.cc eval.cc
  DEPS bipm::core opencv_core opencv_imgproc opencv_imgcodecs opencv_dnn TBB::tbb yaml-cpp)
