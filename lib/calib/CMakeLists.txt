bipm_add_library(NAME calib SOURCES photometric.cc frame_pairs.cc alignment_overlay.cc DEPS bipm::bev bipm::robotcar
                     bipm::camera Ceres::ceres TBB::tbb opencv_core opencv_imgproc opencv_imgcodecs)
