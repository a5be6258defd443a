// The camera library: SDK model and LUT files, the LUT model against an
// analytic radial-tangential lens, and the OpenCV YAML model.
#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <opencv2/calib3d.hpp>
#include <sstream>

#include "camera/camera_model.h"
#include "camera/sdk_model.h"
#include "core/error.h"
#include "testing/test_util.h"

namespace bipm {
namespace {

using testing::WriteText;

namespace fs = std::filesystem;

template <typename Fn>
::testing::AssertionResult ThrowsInputError(Fn fn, const std::vector<std::string>& needles) {
  try {
    fn();
  } catch (const InputError& e) {
    const std::string what = e.what();
    for (const auto& needle : needles) {
      if (what.find(needle) == std::string::npos) {
        return ::testing::AssertionFailure() << "'" << what << "' lacks '" << needle << "'";
      }
    }
    return ::testing::AssertionSuccess();
  } catch (const std::exception& e) {
    return ::testing::AssertionFailure() << "threw a non-InputError: " << e.what();
  }
  return ::testing::AssertionFailure() << "did not throw";
}

TEST(SdkModel, CameraDirectoryToModelName) {
  EXPECT_EQ(SdkModelNameForCamera("stereo/centre"), "stereo_narrow_left");
  EXPECT_EQ(SdkModelNameForCamera("stereo/centre/"), "stereo_narrow_left");
  EXPECT_EQ(SdkModelNameForCamera("stereo/left"), "stereo_wide_left");
  EXPECT_EQ(SdkModelNameForCamera("stereo/right"), "stereo_wide_right");
  EXPECT_EQ(SdkModelNameForCamera("mono_left"), "mono_left");
  EXPECT_EQ(SdkModelNameForCamera("mono_right"), "mono_right");
  EXPECT_EQ(SdkModelNameForCamera("mono_rear"), "mono_rear");
  EXPECT_THROW(SdkModelNameForCamera("stereo"), Error);
  EXPECT_THROW(SdkModelNameForCamera("lms_front"), Error);
}

TEST(SdkModel, ReadsEveryRealModelFile) {
  const auto sdk = testing::SdkReferenceDir();
  if (!sdk) GTEST_SKIP() << "../shared/robotcar-sdk-reference not present";
  int files = 0;
  for (const auto& entry : fs::directory_iterator(*sdk / "models")) {
    if (entry.path().extension() != ".txt") continue;
    ++files;
    std::ifstream in(entry.path());
    std::vector<double> numbers;
    double v;
    while (in >> v) numbers.push_back(v);
    ASSERT_EQ(numbers.size(), 20u) << entry.path();
    const SdkIntrinsics intrinsics = ReadSdkIntrinsics(entry.path());
    EXPECT_DOUBLE_EQ(intrinsics.fx, numbers[0]);
    EXPECT_DOUBLE_EQ(intrinsics.fy, numbers[1]);
    EXPECT_DOUBLE_EQ(intrinsics.cx, numbers[2]);
    EXPECT_DOUBLE_EQ(intrinsics.cy, numbers[3]);
    for (int r = 0; r < 4; ++r) {
      for (int c = 0; c < 4; ++c) {
        EXPECT_DOUBLE_EQ(intrinsics.camera_from_image.matrix()(r, c), numbers[4 + 4 * r + c]);
      }
    }
    // Every SDK model has the RobotCar axes permutation; the right cameras
    // sit along +y (right) by the stereo baseline.
    EXPECT_LT((intrinsics.camera_from_image.linear() - RobotcarCameraFromImage().linear()).norm(),
              1e-5);
    const std::string name = entry.path().stem().string();
    const double baseline = name == "stereo_wide_right"     ? 0.239983
                            : name == "stereo_narrow_right" ? 0.119997
                                                            : 0.0;
    EXPECT_NEAR(intrinsics.camera_from_image.translation().y(), baseline, 1e-9) << name;
  }
  EXPECT_EQ(files, 7);
}

TEST(SdkModel, IntrinsicsRoundTripAndBadFiles) {
  testing::TempDir dir;
  SdkIntrinsics intrinsics;
  intrinsics.fx = 964.828979;
  intrinsics.fy = 964.828979;
  intrinsics.cx = 643.788025;
  intrinsics.cy = 484.40799;
  intrinsics.camera_from_image = RobotcarCameraFromImage();
  intrinsics.camera_from_image.translation().y() = 0.24;
  const fs::path path = dir.path() / "cam.txt";
  WriteSdkIntrinsics(path, intrinsics);
  const SdkIntrinsics back = ReadSdkIntrinsics(path);
  EXPECT_NEAR(back.fx, intrinsics.fx, 1e-6);
  EXPECT_NEAR(back.cy, intrinsics.cy, 1e-6);
  EXPECT_TRUE(back.camera_from_image.isApprox(intrinsics.camera_from_image, 1e-6));

  const fs::path missing = dir.path() / "missing.txt";
  EXPECT_TRUE(ThrowsInputError([&] { ReadSdkIntrinsics(missing); }, {missing.string()}));
  const fs::path short_file = dir.path() / "short.txt";
  WriteText(short_file, "1 2 3 4\n0 0 1 0\n1 0 0 0\n");
  EXPECT_TRUE(
      ThrowsInputError([&] { ReadSdkIntrinsics(short_file); }, {short_file.string(), "got 3"}));
  const fs::path nan = dir.path() / "nan.txt";
  WriteText(nan, "1 2 3 4\n0 0 1 0\n1 nan 0 0\n0 1 0 0\n0 0 0 1\n");
  EXPECT_TRUE(ThrowsInputError([&] { ReadSdkIntrinsics(nan); }, {nan.string() + ":3:", "nan"}));
  const fs::path three = dir.path() / "three.txt";
  WriteText(three, "1 2 3\n");
  EXPECT_TRUE(
      ThrowsInputError([&] { ReadSdkIntrinsics(three); }, {three.string() + ":1:", "expected 4"}));
  const fs::path skew = dir.path() / "skew.txt";
  WriteText(skew, "1 2 3 4\n2 0 1 0\n1 0 0 0\n0 1 0 0\n0 0 0 1\n");
  EXPECT_TRUE(ThrowsInputError([&] { ReadSdkIntrinsics(skew); }, {skew.string(), "rigid"}));
  const fs::path negative = dir.path() / "negative.txt";
  WriteText(negative, "-1 2 3 4\n0 0 1 0\n1 0 0 0\n0 1 0 0\n0 0 0 1\n");
  EXPECT_TRUE(
      ThrowsInputError([&] { ReadSdkIntrinsics(negative); }, {negative.string() + ":1:", "> 0"}));
}

TEST(SdkModel, LutRoundTripAndWrongLength) {
  testing::TempDir dir;
  const int width = 5, height = 3;
  std::vector<double> x, y;
  for (int i = 0; i < width * height; ++i) {
    x.push_back(0.5 * i);
    y.push_back(100.0 - i);
  }
  const fs::path path = dir.path() / "cam_distortion_lut.bin";
  WriteSdkLut(path, x, y);
  EXPECT_EQ(fs::file_size(path), 2u * 15u * 8u);
  // Layout: N x values then N y values, float64.
  std::ifstream in(path, std::ios::binary);
  std::vector<double> raw(30);
  in.read(reinterpret_cast<char*>(raw.data()), 240);
  EXPECT_DOUBLE_EQ(raw[14], x[14]);
  EXPECT_DOUBLE_EQ(raw[15], y[0]);
  std::vector<double> rx, ry;
  ReadSdkLut(path, width, height, &rx, &ry);
  EXPECT_EQ(rx, x);
  EXPECT_EQ(ry, y);
  EXPECT_TRUE(ThrowsInputError([&] { ReadSdkLut(path, 6, 3, &rx, &ry); },
                               {path.string(), "240 bytes", "6x3"}));
  x[7] = std::nan("");
  WriteSdkLut(path, x, y);
  EXPECT_TRUE(ThrowsInputError([&] { ReadSdkLut(path, width, height, &rx, &ry); },
                               {path.string(), "non-finite", "row 1, col 2"}));
  EXPECT_TRUE(ThrowsInputError([&] { ReadSdkLut(dir.path() / "absent.bin", 5, 3, &rx, &ry); },
                               {"absent.bin"}));
  EXPECT_THROW(ReadSdkLut(path, 100000, 100000, &rx, &ry), Error);
}

// A lens with known radial-tangential distortion; the LUT is generated from
// it exactly as the SDK's LUTs are defined (raw position of each undistorted pixel).
struct AnalyticLens {
  int width = 64, height = 48;
  Eigen::Matrix3d K_undistorted, K_raw;
  RadialTangential distortion;
  AnalyticLens() {
    K_undistorted << 40, 0, 31.5, 0, 40, 23.5, 0, 0, 1;
    K_raw << 42, 0, 32.0, 0, 41, 24.0, 0, 0, 1;
    distortion.k1 = -0.3;
    distortion.k2 = 0.1;
    distortion.p1 = 0.001;
    distortion.p2 = -0.0005;
    distortion.k3 = 0.0;
  }
  Eigen::Vector2d Raw(const Eigen::Vector2d& undistorted) const {
    const Eigen::Vector2d n((undistorted.x() - K_undistorted(0, 2)) / K_undistorted(0, 0),
                            (undistorted.y() - K_undistorted(1, 2)) / K_undistorted(1, 1));
    const Eigen::Vector2d d = distortion.Distort(n);
    return {K_raw(0, 0) * d.x() + K_raw(0, 2), K_raw(1, 1) * d.y() + K_raw(1, 2)};
  }
  LutCameraModel MakeLutModel() const {
    std::vector<double> x, y;
    for (int v = 0; v < height; ++v) {
      for (int u = 0; u < width; ++u) {
        const Eigen::Vector2d raw = Raw(Eigen::Vector2d(u, v));
        x.push_back(raw.x());
        y.push_back(raw.y());
      }
    }
    return LutCameraModel(width, height, K_undistorted, RobotcarCameraFromImage().inverse(), x, y,
                          "analytic");
  }
};

TEST(LutModel, MatchesTheAnalyticLens) {
  const AnalyticLens lens;
  const LutCameraModel model = lens.MakeLutModel();
  // At LUT nodes exactly; between them within the bilinear error of a smooth map.
  for (double v = 0; v <= 47; v += 0.37) {
    for (double u = 0; u <= 63; u += 0.41) {
      const auto raw = model.UndistortedToRaw(Eigen::Vector2d(u, v));
      ASSERT_TRUE(raw);
      EXPECT_LT((*raw - lens.Raw(Eigen::Vector2d(u, v))).norm(), 0.02) << u << "," << v;
    }
  }
  EXPECT_LT((*model.UndistortedToRaw({10, 20}) - lens.Raw({10, 20})).norm(), 1e-12);
  EXPECT_FALSE(model.UndistortedToRaw({-0.1, 5}));
  EXPECT_FALSE(model.UndistortedToRaw({5, 47.01}));
  // Camera point (x forward, y right, z down) -> undistorted -> raw.
  const Eigen::Vector3d p_in_camera(2.0, 0.4, 0.2);
  const auto undistorted = model.ProjectToUndistorted(p_in_camera);
  ASSERT_TRUE(undistorted);
  EXPECT_NEAR(undistorted->x(), 40 * 0.2 + 31.5, 1e-12);
  EXPECT_NEAR(undistorted->y(), 40 * 0.1 + 23.5, 1e-12);
  const auto raw = model.ProjectToRaw(p_in_camera);
  ASSERT_TRUE(raw);
  EXPECT_LT((*raw - lens.Raw(*undistorted)).norm(), 0.02);
  EXPECT_FALSE(model.ProjectToRaw(Eigen::Vector3d(-1, 0, 0)));
  // The ray through the projected pixel points back at the point.
  EXPECT_LT((model.RayFromUndistorted(*undistorted) - p_in_camera.normalized()).norm(), 1e-12);
  // Raw -> undistorted inverts the LUT.
  for (const Eigen::Vector2d& p :
       {Eigen::Vector2d(31.5, 23.5), Eigen::Vector2d(10.3, 7.7), Eigen::Vector2d(50.2, 40.9)}) {
    const auto back = model.RawToUndistorted(*model.UndistortedToRaw(p));
    ASSERT_TRUE(back) << p.transpose();
    EXPECT_LT((*back - p).norm(), 1e-4) << p.transpose();
  }
}

TEST(LutModel, UndistortedImageIsTheAnalyticAnswer) {
  // A raw image that is linear in (x, y): bilinear sampling of it is exact, so
  // the undistorted image must be the linear function at the lens's raw positions.
  const AnalyticLens lens;
  const LutCameraModel model = lens.MakeLutModel();
  cv::Mat raw(lens.height, lens.width, CV_32FC1);
  for (int y = 0; y < lens.height; ++y) {
    for (int x = 0; x < lens.width; ++x) raw.at<float>(y, x) = 2.0f * x + 3.0f * y + 5.0f;
  }
  const cv::Mat undistorted = model.Undistort(raw);
  ASSERT_EQ(undistorted.size(), raw.size());
  int compared = 0;
  for (int v = 0; v < lens.height; ++v) {
    for (int u = 0; u < lens.width; ++u) {
      const Eigen::Vector2d r = lens.Raw(Eigen::Vector2d(u, v));
      if (r.x() < 0 || r.y() < 0 || r.x() > lens.width - 1 || r.y() > lens.height - 1) continue;
      ++compared;
      // cv::remap samples at 1/32 pixel steps: at most 1/64 pixel off per axis.
      EXPECT_NEAR(undistorted.at<float>(v, u), 2.0 * r.x() + 3.0 * r.y() + 5.0, 5.0 / 64 + 1e-3)
          << u << "," << v;
    }
  }
  EXPECT_GT(compared, lens.width * lens.height / 2);
  EXPECT_THROW(model.Undistort(cv::Mat(10, 10, CV_32FC1)), Error);
}

TEST(OpencvModel, AgreesWithOpencvProjectPoints) {
  const AnalyticLens lens;
  const OpencvCameraModel model(lens.width, lens.height, lens.K_undistorted, lens.K_raw,
                                lens.distortion, RobotcarCameraFromImage().inverse());
  cv::Mat K_raw = (cv::Mat_<double>(3, 3) << 42, 0, 32, 0, 41, 24, 0, 0, 1);
  cv::Mat dist = (cv::Mat_<double>(1, 5) << -0.3, 0.1, 0.001, -0.0005, 0.0);
  for (const Eigen::Vector2d& n :
       {Eigen::Vector2d(0.1, -0.2), Eigen::Vector2d(-0.5, 0.4), Eigen::Vector2d(0.7, 0.55)}) {
    std::vector<cv::Point3d> object = {{n.x(), n.y(), 1.0}};
    std::vector<cv::Point2d> projected;
    cv::projectPoints(object, cv::Vec3d(0, 0, 0), cv::Vec3d(0, 0, 0), K_raw, dist, projected);
    const Eigen::Vector2d undistorted(40 * n.x() + 31.5, 40 * n.y() + 23.5);
    const auto raw = model.UndistortedToRaw(undistorted);
    ASSERT_TRUE(raw);
    EXPECT_NEAR(raw->x(), projected[0].x, 1e-9);
    EXPECT_NEAR(raw->y(), projected[0].y, 1e-9);
    const auto back = model.RawToUndistorted(*raw);
    ASSERT_TRUE(back);
    EXPECT_LT((*back - undistorted).norm(), 1e-6);
  }
}

TEST(OpencvModel, ReadsYamlAndRejectsBadFiles) {
  testing::TempDir dir;
  const fs::path path = dir.path() / "camera.yaml";
  {
    cv::FileStorage out(path.string(), cv::FileStorage::WRITE);
    out << "image_width" << 640 << "image_height" << 480;
    out << "camera_matrix" << (cv::Mat_<double>(3, 3) << 500, 0, 320, 0, 505, 240, 0, 0, 1);
    out << "distortion_coefficients" << (cv::Mat_<double>(1, 5) << -0.2, 0.05, 0.001, 0.002, 0.01);
  }
  const auto model = OpencvCameraModel::FromYaml(path.string());
  EXPECT_EQ(model->width(), 640);
  EXPECT_EQ(model->height(), 480);
  EXPECT_DOUBLE_EQ(model->K()(1, 1), 505);
  EXPECT_DOUBLE_EQ(model->K_raw()(0, 2), 320);
  EXPECT_DOUBLE_EQ(model->distortion().k1, -0.2);
  EXPECT_DOUBLE_EQ(model->distortion().p2, 0.002);
  EXPECT_DOUBLE_EQ(model->distortion().k3, 0.01);
  EXPECT_TRUE(model->image_from_camera().isApprox(RobotcarCameraFromImage().inverse()));

  const fs::path no_matrix = dir.path() / "no_matrix.yaml";
  {
    cv::FileStorage out(no_matrix.string(), cv::FileStorage::WRITE);
    out << "image_width" << 640 << "image_height" << 480;
    out << "distortion_coefficients" << (cv::Mat_<double>(1, 4) << 0, 0, 0, 0);
  }
  EXPECT_TRUE(ThrowsInputError([&] { OpencvCameraModel::FromYaml(no_matrix.string()); },
                               {no_matrix.string(), "camera_matrix"}));
  const fs::path three = dir.path() / "three.yaml";
  {
    cv::FileStorage out(three.string(), cv::FileStorage::WRITE);
    out << "image_width" << 640 << "image_height" << 480;
    out << "camera_matrix" << (cv::Mat_<double>(3, 3) << 500, 0, 320, 0, 505, 240, 0, 0, 1);
    out << "distortion_coefficients" << (cv::Mat_<double>(1, 3) << 0, 0, 0);
  }
  EXPECT_TRUE(ThrowsInputError([&] { OpencvCameraModel::FromYaml(three.string()); },
                               {three.string(), "4 or 5"}));
  const fs::path no_size = dir.path() / "no_size.yaml";
  {
    cv::FileStorage out(no_size.string(), cv::FileStorage::WRITE);
    out << "camera_matrix" << (cv::Mat_<double>(3, 3) << 500, 0, 320, 0, 505, 240, 0, 0, 1);
    out << "distortion_coefficients" << (cv::Mat_<double>(1, 4) << 0, 0, 0, 0);
  }
  EXPECT_TRUE(ThrowsInputError([&] { OpencvCameraModel::FromYaml(no_size.string()); },
                               {no_size.string(), "size"}));
  const fs::path garbage = dir.path() / "garbage.yaml";
  WriteText(garbage, "%YAML:1.0\n---\ncamera_matrix: [unclosed\n");
  EXPECT_TRUE(
      ThrowsInputError([&] { OpencvCameraModel::FromYaml(garbage.string()); }, {garbage.string()}));
  EXPECT_TRUE(
      ThrowsInputError([&] { OpencvCameraModel::FromYaml((dir.path() / "absent.yaml").string()); },
                       {"absent.yaml"}));
}

TEST(SdkModel, LoadsModelDirectoryAndNamesMissingFiles) {
  testing::TempDir dir;
  const AnalyticLens lens;
  SdkIntrinsics intrinsics;
  intrinsics.fx = intrinsics.fy = 40;
  intrinsics.cx = 31.5;
  intrinsics.cy = 23.5;
  intrinsics.camera_from_image = RobotcarCameraFromImage();
  WriteSdkIntrinsics(dir.path() / "stereo_narrow_left.txt", intrinsics);
  const LutCameraModel reference = lens.MakeLutModel();
  WriteSdkLut(dir.path() / "stereo_narrow_left_distortion_lut.bin", reference.lut_x(),
              reference.lut_y());
  const auto model = LoadSdkCameraModel(dir.path(), "stereo_narrow_left", 64, 48);
  EXPECT_EQ(model->width(), 64);
  EXPECT_DOUBLE_EQ(model->K()(0, 2), 31.5);
  EXPECT_EQ(model->lut_x(), reference.lut_x());
  // Image size not matching the LUT.
  EXPECT_TRUE(
      ThrowsInputError([&] { LoadSdkCameraModel(dir.path(), "stereo_narrow_left", 1280, 960); },
                       {"stereo_narrow_left_distortion_lut.bin", "1280x960"}));
  EXPECT_TRUE(ThrowsInputError([&] { LoadSdkCameraModel(dir.path(), "mono_left", 64, 48); },
                               {"mono_left.txt", "missing"}));
  fs::copy_file(dir.path() / "stereo_narrow_left.txt", dir.path() / "mono_rear.txt");
  EXPECT_TRUE(ThrowsInputError([&] { LoadSdkCameraModel(dir.path(), "mono_rear", 64, 48); },
                               {"mono_rear_distortion_lut.bin", "missing"}));
}

}  // namespace
}  // namespace bipm
