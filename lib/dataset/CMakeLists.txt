# The dataset layer: traversal selection and download checks (manifest_*),
# training pairs. Append new sources to this list.
set(BIPM_DATASET_SOURCES
  manifest_select.cc
  manifest_check.cc
  splits.cc
  pairs_manifest.cc
  dataset_lock.cc
  dataset_writer.cc
  pairs.cc
  pairs_shards.cc
  pairs_ground_truth.cc
  pairs_bench.cc
)
bipm_add_library(NAME dataset
  SOURCES ${BIPM_DATASET_SOURCES}
  DEPS bipm::core yaml-cpp)
# Training pairs (pairs.cc) build on the BEV, reader and synthetic layers.
target_link_libraries(bipm_dataset PUBLIC bipm::bev bipm::robotcar PkgConfig::GEOGRAPHICLIB opencv_imgcodecs)
if(TARGET bipm_synth)
  target_link_libraries(bipm_dataset PUBLIC bipm::synth)
endif()
