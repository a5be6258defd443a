# The dataset layer: the pairs dataset's own formats (manifest records,
# splits, the atomic writer and its lock), traversal selection and download
# checks (manifest_*). The pairs runner that writes it is in lib/pipeline.
# Append new sources to this list.
set(BIPM_DATASET_SOURCES
  manifest_select.cc
  manifest_check.cc
  splits.cc
  pairs_manifest.cc
  dataset_lock.cc
  dataset_writer.cc
)
bipm_add_library(NAME dataset
  SOURCES ${BIPM_DATASET_SOURCES}
  DEPS bipm::core yaml-cpp)
# Download checks read traversals; splits use UTM tiles.
target_link_libraries(bipm_dataset PUBLIC bipm::robotcar PkgConfig::GEOGRAPHICLIB)
