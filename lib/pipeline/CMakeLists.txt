# The pipeline layer: the runners of the stages (bipm synth, ...). Each reads
# its inputs, composes the algorithms of the layers below, writes its outputs
# and shard records; it may include every lower library.
set(BIPM_PIPELINE_SOURCES
  synth.cc
)
bipm_add_library(NAME pipeline
  SOURCES ${BIPM_PIPELINE_SOURCES}
  DEPS bipm::infer bipm::dataset bipm::calib bipm::synth bipm::bev bipm::robotcar bipm::camera
       bipm::image bipm::geometry bipm::core Ceres::ceres TBB::tbb yaml-cpp opencv_core
       opencv_imgproc opencv_imgcodecs opencv_dnn PkgConfig::GEOGRAPHICLIB)
