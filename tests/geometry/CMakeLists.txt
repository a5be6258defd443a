bipm_add_test(NAME geometry SOURCES pose_test.cc road_plane_test.cc DEPS bipm::geometry bipm_testing)
