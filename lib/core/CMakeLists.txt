bipm_add_library(NAME core
  SOURCES error.cc log.cc files.cc hash.cc order_statistic.cc png.cc progress.cc parallel.cc shard.cc
  DEPS TBB::tbb ZLIB::ZLIB yaml-cpp)
