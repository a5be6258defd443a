bipm_add_test(NAME core SOURCES files_test.cc order_statistic_test.cc png_test.cc shard_record_test.cc
  DEPS bipm::core bipm_testing opencv_core opencv_imgproc opencv_imgcodecs)
