bipm_add_library(NAME camera
  SOURCES camera_model.cc sdk_model.cc
  DEPS bipm::geometry opencv_core opencv_imgproc opencv_calib3d)
