bipm_add_test(NAME robotcar
  SOURCES readers_test.cc poses_test.cc inspect_test.cc tiny_traversal.cc
  DEPS bipm::robotcar bipm_testing opencv_imgcodecs)
add_dependencies(test_robotcar bipm)
