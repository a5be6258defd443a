bipm_add_library(NAME image
  SOURCES bayer.cc png_io.cc
  DEPS bipm::core opencv_core opencv_imgproc)
