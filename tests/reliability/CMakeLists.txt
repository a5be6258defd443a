# Fault injection over whole `bipm` commands on a generated traversal, and the
# input-size limits of the readers. See docs/reliability.md.
bipm_add_test(NAME reliability SOURCES reliability_test.cc
  DEPS bipm::bev bipm::robotcar bipm::camera bipm::core opencv_imgcodecs bipm_testing
  LABELS reliability TIMEOUT 300)
add_dependencies(test_reliability bipm)
