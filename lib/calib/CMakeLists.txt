bipm_add_library(NAME calib
  SOURCES photometric.cc
  DEPS bipm::camera Ceres::ceres TBB::tbb opencv_core opencv_imgproc)
