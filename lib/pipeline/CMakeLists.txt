# The pipeline layer: the runners of the stages (bipm synth, synth-gt, ipm, demosaic,
# calibrate, eval, pairs, bench, merge). Each reads its inputs, composes the algorithms of
# the layers below, writes its outputs and shard records; it may include
# every lower library.
set(BIPM_PIPELINE_SOURCES
  synth.cc
  synth_gt.cc
  ipm.cc
  ipm_shards.cc
  ipm_bench.cc
  demosaic_frames.cc
  calibrate.cc
  eval.cc
  eval_results.cc
  eval_report.cc
  eval_shards.cc
  merge.cc
  pairs.cc
  pairs_shards.cc
  pairs_ground_truth.cc
  pairs_bench.cc
)
bipm_add_library(NAME pipeline
  SOURCES ${BIPM_PIPELINE_SOURCES}
  DEPS bipm::infer bipm::dataset bipm::calib bipm::synth bipm::bev bipm::robotcar bipm::camera
       bipm::image bipm::geometry bipm::core Ceres::ceres TBB::tbb yaml-cpp opencv_core
       opencv_imgproc opencv_imgcodecs opencv_dnn PkgConfig::GEOGRAPHICLIB)
# Unity builds batch the files of one stage together, as they were in their
# old libraries, so that the helpers of different runners (each in its file's
# anonymous namespace) never meet in one translation unit.
if(CMAKE_UNITY_BUILD)
  set_target_properties(bipm_pipeline PROPERTIES UNITY_BUILD_MODE GROUP)
  set_source_files_properties(synth.cc synth_gt.cc PROPERTIES UNITY_GROUP synth)
  set_source_files_properties(ipm.cc ipm_shards.cc PROPERTIES UNITY_GROUP ipm)
  set_source_files_properties(ipm_bench.cc PROPERTIES UNITY_GROUP ipm_bench)
  set_source_files_properties(demosaic_frames.cc PROPERTIES UNITY_GROUP demosaic)
  set_source_files_properties(calibrate.cc PROPERTIES UNITY_GROUP calibrate)
  set_source_files_properties(eval.cc eval_results.cc eval_report.cc eval_shards.cc merge.cc
                              PROPERTIES UNITY_GROUP eval)
  set_source_files_properties(pairs.cc pairs_shards.cc pairs_ground_truth.cc pairs_bench.cc
                              PROPERTIES UNITY_GROUP pairs)
endif()
