bipm_add_test(NAME image SOURCES demosaic_test.cc png_io_test.cc
  DEPS bipm::image bipm_testing opencv_imgcodecs)
