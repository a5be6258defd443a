bipm_add_library(NAME geometry
  SOURCES pose.cc trajectory.cc road_plane.cc
  DEPS bipm::core Eigen3::Eigen)
