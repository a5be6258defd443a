bipm_add_library(NAME synth
  SOURCES synth_options.cc road.cc world.cc scene.cc story.cc traffic.cc robotcar_writer.cc ground_truth.cc ground_truth_writer.cc
  DEPS bipm::image bipm::camera bipm::geometry bipm::core opencv_core opencv_imgproc opencv_imgcodecs
       TBB::tbb yaml-cpp PkgConfig::GEOGRAPHICLIB)
