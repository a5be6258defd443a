#include "bev/calibration.h"

#include <gtest/gtest.h>

#include <opencv2/imgcodecs.hpp>
#include <set>
#include <string>

#include "bev/bev_test_util.h"
#include "camera/sdk_model.h"
#include "core/error.h"
#include "core/files.h"
#include "testing/test_util.h"

namespace bipm {
namespace {

const fs::path kSource(BIPM_SOURCE_DIR);

TEST(Calibration, ShippedRobotcarFileHasSdkIntrinsics) {
  const Calibration calib = LoadCalibration(kSource / "calib/robotcar/stereo_centre.yaml");
  EXPECT_EQ(calib.camera_dir, "stereo/centre");
  EXPECT_EQ(calib.image_width, 1280);
  EXPECT_EQ(calib.image_height, 960);
  EXPECT_EQ(calib.model.kind, "sdk");
  EXPECT_EQ(calib.model.sdk_name, "stereo_narrow_left");
  ASSERT_TRUE(calib.model.intrinsics.has_value());
  EXPECT_DOUBLE_EQ((*calib.model.intrinsics)[0], 964.828979);
  EXPECT_DOUBLE_EQ((*calib.model.intrinsics)[2], 643.788025);
  EXPECT_DOUBLE_EQ((*calib.model.intrinsics)[3], 484.407990);
  EXPECT_TRUE(calib.VehicleFromCamera().isApprox(Pose::Identity()));
  EXPECT_EQ(calib.grid.rows() % 16, 0);
  EXPECT_EQ(calib.grid.cols() % 16, 0);
  EXPECT_NE(calib.leading_comment.find("INITIAL GUESS"), std::string::npos);
  if (const auto sdk = testing::SdkReferenceDir()) {
    const SdkIntrinsics reference = ReadSdkIntrinsics(*sdk / "models/stereo_narrow_left.txt");
    EXPECT_NEAR((*calib.model.intrinsics)[0], reference.fx, 1e-6);
    EXPECT_NEAR((*calib.model.intrinsics)[1], reference.fy, 1e-6);
    EXPECT_NEAR((*calib.model.intrinsics)[2], reference.cx, 1e-6);
    EXPECT_NEAR((*calib.model.intrinsics)[3], reference.cy, 1e-6);
  }
  for (const char* name : {"calib/synth/demo.yaml", "calib/synth/test.yaml"}) {
    EXPECT_NO_THROW(LoadCalibration(kSource / name)) << name;
  }
}

TEST(Calibration, SaveLoadRoundTripKeepsEveryValueAndTheComment) {
  testing::TempDir dir;
  Calibration calib;
  calib.camera_dir = "mono_left";
  calib.image_width = 1024;
  calib.image_height = 1024;
  calib.bayer = "RGGB";
  calib.model.kind = "opencv";
  calib.model.opencv_yaml = "cam \"odd\".yaml";
  calib.model.intrinsics = std::array<double, 4>{400.1, 400.2, 511.5, 512.25};
  calib.vehicle_from_camera = {0.1, -0.2, 0.3, 0.01, -0.02, 1.0 / 3.0};
  calib.road_plane = {1.234567890123, -0.0512345678901, 0.003};
  calib.grid.x_min = 2.0;
  calib.grid.x_max = 34.0;
  calib.grid.resolution = 0.1;
  calib.grid_multiple_of = 8;
  calib.ego_mask.bonnet_row = 900;
  calib.ego_mask.polygon = {{0, 1000}, {1023.5, 1000}, {512, 950.25}};
  calib.ego_mask.png = "ego.png";
  SaveCalibration(dir.path() / "c.yaml", calib, "first line\n# second line");
  const std::string text = ReadFileToString(dir.path() / "c.yaml");
  EXPECT_EQ(text.rfind("# first line\n# second line\n\n", 0), 0u);
  const Calibration back = LoadCalibration(dir.path() / "c.yaml");
  EXPECT_EQ(back.camera_dir, calib.camera_dir);
  EXPECT_EQ(back.image_width, 1024);
  EXPECT_EQ(back.bayer, "RGGB");
  EXPECT_EQ(back.model.kind, "opencv");
  EXPECT_EQ(back.model.opencv_yaml, calib.model.opencv_yaml);
  EXPECT_EQ(*back.model.intrinsics, *calib.model.intrinsics);
  EXPECT_EQ(back.vehicle_from_camera, calib.vehicle_from_camera);  // bit exact
  EXPECT_EQ(back.road_plane.height, calib.road_plane.height);
  EXPECT_EQ(back.road_plane.pitch, calib.road_plane.pitch);
  EXPECT_EQ(back.grid.x_max, 34.0);
  EXPECT_EQ(back.grid_multiple_of, 8);
  EXPECT_EQ(back.ego_mask.polygon, calib.ego_mask.polygon);
  EXPECT_EQ(back.base_dir, dir.path());
  EXPECT_EQ(back.leading_comment, "# first line\n# second line\n");
  // Saving the loaded file with its own comment reproduces it byte for byte.
  SaveCalibration(dir.path() / "d.yaml", back, back.leading_comment);
  EXPECT_EQ(ReadFileToString(dir.path() / "d.yaml"), text);
}

TEST(Calibration, BadFilesNameTheLine) {
  testing::TempDir dir;
  const fs::path path = dir.path() / "bad.yaml";
  WriteFileAtomic(path, "camera:\n  dir: stereo/centre\nroad_plane:\n  height: 1.5\n  pich: 0.1\n");
  try {
    LoadCalibration(path);
    FAIL() << "unknown key accepted";
  } catch (const InputError& e) {
    EXPECT_EQ(e.line(), 5);
    EXPECT_NE(std::string(e.what()).find("road_plane.pich"), std::string::npos) << e.what();
  }
  WriteFileAtomic(path, "road_plane:\n  height: abc\n");
  EXPECT_THROW(LoadCalibration(path), InputError);
  WriteFileAtomic(path, "road_plane:\n  height: -3\n");
  EXPECT_THROW(LoadCalibration(path), InputError);
  WriteFileAtomic(path, "bev:\n  resolution: 0.07\n");  // not a multiple of 16 rows
  EXPECT_THROW(LoadCalibration(path), InputError);
  WriteFileAtomic(path, "camera: [1, 2\n");
  EXPECT_THROW(LoadCalibration(path), InputError);
  WriteFileAtomic(path, "");
  EXPECT_THROW(LoadCalibration(path), InputError);
  EXPECT_THROW(LoadCalibration(dir.path() / "missing.yaml"), Error);
}

TEST(Calibration, OverridesChangeOneValue) {
  Calibration calib;
  ApplyOverride(&calib, "road_plane.pitch=-0.05");
  EXPECT_DOUBLE_EQ(calib.road_plane.pitch, -0.05);
  ApplyOverride(&calib, "camera.vehicle_from_camera=[1, 2, 3, 0, 0, 0]");
  EXPECT_DOUBLE_EQ(calib.vehicle_from_camera[2], 3.0);
  ApplyOverride(&calib, "camera.model.models_dir=/data/models");
  EXPECT_EQ(calib.model.models_dir, "/data/models");
  ApplyOverride(&calib, "bev.resolution=0.1");
  EXPECT_EQ(calib.grid.rows(), 256);
  const Calibration before = calib;
  EXPECT_THROW(ApplyOverride(&calib, "road_plane.pich=0.1"), Error);
  EXPECT_THROW(ApplyOverride(&calib, "road_plane.height=-1"), Error);
  EXPECT_THROW(ApplyOverride(&calib, "road_plane"), Error);
  EXPECT_THROW(ApplyOverride(&calib, "nothing.here=1"), Error);
  EXPECT_DOUBLE_EQ(calib.road_plane.height, before.road_plane.height);
  EXPECT_DOUBLE_EQ(calib.road_plane.pitch, -0.05);
}

TEST(Calibration, CameraModelFromSdkDirectoryWithChecks) {
  testing::TempDir dir;
  const auto camera = testing::MakeTestCamera(testing::TestBarrel());
  const auto lut = testing::MakeLutCamera(*camera);
  CreateDirectories(dir.path() / "calibs" / "models");
  SdkIntrinsics intrinsics;
  intrinsics.fx = 240;
  intrinsics.fy = 240;
  intrinsics.cx = 160.3;
  intrinsics.cy = 120.7;
  intrinsics.camera_from_image = RobotcarCameraFromImage();
  WriteSdkIntrinsics(dir.path() / "calibs/models/test_cam.txt", intrinsics);
  WriteSdkLut(dir.path() / "calibs/models/test_cam_distortion_lut.bin", lut->lut_x(), lut->lut_y());
  Calibration calib;
  calib.image_width = 320;
  calib.image_height = 240;
  calib.model.sdk_name = "test_cam";
  calib.model.models_dir = "models";  // relative to the calibration file
  calib.base_dir = dir.path() / "calibs";
  calib.grid = testing::TestGrid();
  const auto loaded = LoadCameraModel(calib, dir.path() / "traversal", "");
  EXPECT_EQ(loaded->width(), 320);
  EXPECT_NEAR(loaded->K()(0, 2), 160.3, 1e-9);
  const auto raw = loaded->UndistortedToRaw(Eigen::Vector2d(30, 40));
  ASSERT_TRUE(raw.has_value());
  EXPECT_LT((*raw - *camera->UndistortedToRaw(Eigen::Vector2d(30, 40))).norm(), 1e-9);
  // Default: <traversal>/models; the command's override wins over both.
  EXPECT_EQ(ResolveModelsDir(calib, "/t", ""), dir.path() / "calibs" / "models");
  EXPECT_EQ(ResolveModelsDir(calib, "/t", "/o"), fs::path("/o"));
  calib.model.models_dir.clear();
  EXPECT_EQ(ResolveModelsDir(calib, "/t", ""), fs::path("/t/models"));
  EXPECT_THROW(LoadCameraModel(calib, dir.path() / "traversal", ""), Error);  // no models there
  // Expected intrinsics that do not match: a clear error.
  calib.model.intrinsics = std::array<double, 4>{964.828979, 964.828979, 643.788025, 484.40799};
  EXPECT_THROW(LoadCameraModel(calib, dir.path() / "traversal", dir.path() / "calibs/models"),
               Error);
  calib.model.intrinsics = std::array<double, 4>{240, 240, 160.3, 120.7};
  EXPECT_NO_THROW(LoadCameraModel(calib, dir.path() / "traversal", dir.path() / "calibs/models"));
}

TEST(Calibration, EgoMaskCombinesRowsPolygonAndPng) {
  testing::TempDir dir;
  Calibration calib;
  calib.image_width = 64;
  calib.image_height = 48;
  calib.grid = testing::TestGrid();
  EXPECT_EQ(cv::countNonZero(BuildEgoMask(calib)), 0);
  calib.ego_mask.bonnet_row = 40;
  calib.ego_mask.polygon = {{0, 0}, {9, 0}, {0, 9}};
  cv::Mat png = cv::Mat::zeros(48, 64, CV_8UC1);
  png.at<uint8_t>(20, 50) = 1;
  cv::imwrite((dir.path() / "ego.png").string(), png);
  calib.ego_mask.png = "ego.png";
  calib.base_dir = dir.path();
  const cv::Mat mask = BuildEgoMask(calib);
  EXPECT_EQ(mask.at<uint8_t>(47, 10), 255);
  EXPECT_EQ(mask.at<uint8_t>(39, 10), 0);
  EXPECT_EQ(mask.at<uint8_t>(2, 2), 255);
  EXPECT_EQ(mask.at<uint8_t>(8, 8), 0);
  EXPECT_EQ(mask.at<uint8_t>(20, 50), 255);
  EXPECT_EQ(cv::countNonZero(mask), 8 * 64 + 55 + 1);
  calib.ego_mask.png = "missing.png";
  EXPECT_THROW(BuildEgoMask(calib), InputError);
}

// camera.demosaic: every method round-trips, an absent key is the default, the
// canonical YAML (what `bipm pairs` hashes) changes with it, and a bad name is
// an InputError naming the file and line.
TEST(Calibration, DemosaicKeyRoundTripsAndChangesTheCanonicalText) {
  testing::TempDir dir;
  EXPECT_EQ(Calibration().demosaic, kDefaultDemosaicMethod);
  WriteFileAtomic(dir.path() / "absent.yaml", "camera:\n  dir: stereo/centre\n");
  EXPECT_EQ(LoadCalibration(dir.path() / "absent.yaml").demosaic, kDefaultDemosaicMethod);
  std::set<std::string> texts;
  for (const DemosaicMethod method : {DemosaicMethod::kBilinear, DemosaicMethod::kVng,
                                      DemosaicMethod::kEdgeAware, DemosaicMethod::kMalvar}) {
    Calibration calib;
    calib.demosaic = method;
    const fs::path path = dir.path() / (DemosaicMethodName(method) + ".yaml");
    SaveCalibration(path, calib, "");
    EXPECT_EQ(LoadCalibration(path).demosaic, method) << DemosaicMethodName(method);
    texts.insert(CalibrationToYaml(calib));
    Calibration overridden;
    ApplyOverride(&overridden, "camera.demosaic=" + DemosaicMethodName(method));
    EXPECT_EQ(overridden.demosaic, method);
  }
  EXPECT_EQ(texts.size(), 4u);  // so the calibration hash of `bipm pairs` differs too
  WriteFileAtomic(dir.path() / "upper.yaml", "camera:\n  demosaic: VNG\n");
  EXPECT_EQ(LoadCalibration(dir.path() / "upper.yaml").demosaic, DemosaicMethod::kVng);

  const fs::path bad = dir.path() / "bad.yaml";
  WriteFileAtomic(bad, "camera:\n  dir: stereo/centre\n  demosaic: cubic\n");
  try {
    LoadCalibration(bad);
    FAIL() << "unknown demosaicing method accepted";
  } catch (const InputError& e) {
    const std::string what = e.what();
    EXPECT_EQ(e.line(), 3);
    EXPECT_NE(what.find(bad.string()), std::string::npos) << what;
    EXPECT_NE(what.find("camera.demosaic"), std::string::npos) << what;
    EXPECT_NE(what.find("'cubic'"), std::string::npos) << what;
    EXPECT_NE(what.find("malvar"), std::string::npos) << what;  // the accepted names
  }
  WriteFileAtomic(bad, "camera:\n  demosaic: [1, 2]\n");
  EXPECT_THROW(LoadCalibration(bad), InputError);
  Calibration calib;
  EXPECT_THROW(ApplyOverride(&calib, "camera.demosaic=cubic"), Error);
  EXPECT_EQ(calib.demosaic, kDefaultDemosaicMethod);
}

}  // namespace
}  // namespace bipm
