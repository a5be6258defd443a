bipm_add_library(NAME robotcar
  SOURCES problems.cc text_lines.cc timestamps.cc image.cc extrinsics.cc vo.cc geo.cc ins.cc
          gps.cc traversal.cc inspect.cc
  DEPS bipm::camera bipm::image opencv_core opencv_imgproc opencv_imgcodecs PkgConfig::GEOGRAPHICLIB TBB::tbb)
