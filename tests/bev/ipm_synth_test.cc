// End to end on a synthetic traversal (`bipm synth`, test preset): the IPM of
// frame 0 against the renderer's ground-truth BEV, the map against the true
// lens, the homography against the true marking corners, and `bipm ipm`.
#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "bev/bev_test_util.h"
#include "bev/calibration.h"
#include "bev/homography.h"
#include "bev/sampler.h"
#include "bev/sampling_map.h"
#include "core/error.h"
#include "core/files.h"
#include "pipeline/synth.h"
#include "robotcar/image.h"
#include "robotcar/traversal.h"
#include "synth/ground_truth.h"
#include "testing/test_util.h"

namespace bipm {
namespace {

const fs::path kSource(BIPM_SOURCE_DIR);

class IpmSynthTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new testing::TempDir("bipm_ipm_synth");
    SynthOptions options = SynthPreset("test");
    options.drive.frames = 6;
    // Pixel = 255 * albedo, as the ground-truth BEV: no haze, vignetting or noise.
    options.lighting.fog_distance = 0;
    options.sensor.vignetting = 0;
    options.sensor.read_noise = 0;
    options.sensor.shot_noise = 0;
    options.lighting.exposure_jitter = 0;
    RunSynth(options, traversal());
  }
  static void TearDownTestSuite() {
    delete dir_;
    dir_ = nullptr;
  }
  static fs::path traversal() { return dir_->path() / "traversal"; }
  static testing::TempDir* dir_;
};
testing::TempDir* IpmSynthTest::dir_ = nullptr;

cv::Mat GreyF(const cv::Mat& bgr) {
  cv::Mat grey, f;
  cv::cvtColor(bgr, grey, cv::COLOR_BGR2GRAY);
  grey.convertTo(f, CV_32F);
  return f;
}

TEST_F(IpmSynthTest, FrameZeroMatchesGroundTruthWhereDensityAtLeastOne) {
  const Calibration calib = LoadCalibration(kSource / "calib/synth/test.yaml");
  const auto camera = LoadCameraModel(calib, traversal(), "");
  BevMapper mapper(camera, calib.VehicleFromCamera(), calib.road_plane, calib.grid,
                   BuildEgoMask(calib));
  const BevSamplingMap map = mapper.Map();
  const Traversal t = OpenTraversal(traversal());
  const CameraStream& stream = t.RequireCamera("stereo/centre");
  const cv::Mat raw =
      LoadBayerImage(t.ImagePath(stream, stream.timestamps[0]), BayerPattern::kGBRG);
  const cv::Mat bev = SampleBev(raw, map);
  const SynthGroundTruth gt = LoadSynthGroundTruth(traversal());
  // The calibration holds the true plane.
  EXPECT_NEAR(gt.road_plane.height, calib.road_plane.height, 1e-9);
  EXPECT_NEAR(gt.road_plane.pitch, calib.road_plane.pitch, 1e-9);
  EXPECT_NEAR(gt.road_plane.roll, calib.road_plane.roll, 1e-9);
  const cv::Mat truth = RenderGroundTruthBev(gt, 0, gt.road_plane, calib.grid, 4);
  const cv::Mat dense = (map.density >= 1.0f) & map.valid;
  const cv::Mat sparse = (map.density < 1.0f) & map.valid;
  ASSERT_GT(cv::countNonZero(dense), 500);
  const double psnr = testing::MaskedPsnr(GreyF(bev), GreyF(truth), dense);
  const double psnr_sparse = testing::MaskedPsnr(GreyF(bev), GreyF(truth), sparse);

  // Undistort-then-warp through the same homography, for the figures.
  cv::Matx33d hm;
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) hm(i, j) = map.image_from_bev(i, j);
  cv::Mat two_step;
  cv::warpPerspective(camera->Undistort(raw), two_step, hm, bev.size(),
                      cv::INTER_LINEAR | cv::WARP_INVERSE_MAP);
  const double psnr_two_step = testing::MaskedPsnr(GreyF(two_step), GreyF(truth), dense);
  const double psnr_two_step_sparse = testing::MaskedPsnr(GreyF(two_step), GreyF(truth), sparse);
  std::printf(
      "synth frame 0: IPM vs GT PSNR %.2f dB (density >= 1, %d cells), %.2f dB (< 1); "
      "undistort+warp %.2f / %.2f dB\n",
      psnr, cv::countNonZero(dense), psnr_sparse, psnr_two_step, psnr_two_step_sparse);
  // Threshold from measurement: 27.1 dB (undistort+warp 26.3 dB), see
  // docs/ipm.md; bilinear demosaicing of the Bayer mosaic is the main loss.
  EXPECT_GT(psnr, 25.5);
  EXPECT_GE(psnr + 0.05, psnr_two_step);
  // No image content where the map says invalid.
  cv::Mat invalid_pixels;
  cv::extractChannel(bev, invalid_pixels, 1);
  invalid_pixels.setTo(0, map.valid);
  EXPECT_EQ(cv::countNonZero(invalid_pixels), 0);
}

TEST_F(IpmSynthTest, MaskAndDensityMatchTheTrueLens) {
  const Calibration calib = LoadCalibration(kSource / "calib/synth/test.yaml");
  const auto camera = LoadCameraModel(calib, traversal(), "");
  BevMapper mapper(camera, calib.VehicleFromCamera(), calib.road_plane, calib.grid,
                   BuildEgoMask(calib));
  const BevSamplingMap map = mapper.Map();
  const SynthGroundTruth gt = LoadSynthGroundTruth(traversal());
  const OpencvCameraModel& lens = gt.scene->camera();  // the renderer's own model
  const BevGrid& grid = calib.grid;
  auto raw_of = [&](double r, double c) -> std::optional<Eigen::Vector2d> {
    const Eigen::Vector2d xy = grid.CellCenter(r, c);
    return lens.ProjectToRaw(gt.road_plane.VehicleFromRoad() * Eigen::Vector3d(xy.x(), xy.y(), 0));
  };
  int compared = 0, densities = 0;
  for (int r = 0; r < map.rows; ++r) {
    for (int c = 0; c < map.cols; ++c) {
      const auto raw = raw_of(r, c);
      ASSERT_TRUE(raw.has_value());
      const Eigen::Vector2d xy = grid.CellCenter(r, c);
      const Eigen::Vector2d und = *lens.ProjectToUndistorted(gt.road_plane.VehicleFromRoad() *
                                                             Eigen::Vector3d(xy.x(), xy.y(), 0));
      const double x = raw->x(), y = raw->y();
      const double w = calib.image_width - 1, h = calib.image_height - 1;
      const double margin = 0.05;  // the LUT is a tabulation
      // Valid: the SDK LUT covers the undistorted pixel, the raw pixel is in
      // the image and above the bonnet row.
      auto near = [margin](double value, double edge) { return std::abs(value - edge) < margin; };
      const bool on_edge = near(x, 0) || near(x, w) || near(y, 0) || near(y, h) ||
                           near(y, calib.ego_mask.bonnet_row - 0.5) || near(und.x(), 0) ||
                           near(und.x(), w) || near(und.y(), 0) || near(und.y(), h);
      const bool in_lut = und.x() >= 0 && und.y() >= 0 && und.x() <= w && und.y() <= h;
      const bool expected =
          in_lut && x >= 0 && y >= 0 && x <= w && y <= h && y < calib.ego_mask.bonnet_row - 0.5;
      if (on_edge) continue;
      EXPECT_EQ(map.valid.at<uint8_t>(r, c) != 0, expected) << r << "," << c;
      ++compared;
      if (!expected) continue;
      EXPECT_NEAR(map.raw_x.at<float>(r, c), x, 0.05);
      EXPECT_NEAR(map.raw_y.at<float>(r, c), y, 0.05);
      const auto l = raw_of(r, c - 1), rt = raw_of(r, c + 1), u = raw_of(r - 1, c),
                 d = raw_of(r + 1, c);
      if (r == 0 || c == 0 || r + 1 == map.rows || c + 1 == map.cols) continue;
      if (!map.valid.at<uint8_t>(r, c - 1) || !map.valid.at<uint8_t>(r, c + 1) ||
          !map.valid.at<uint8_t>(r - 1, c) || !map.valid.at<uint8_t>(r + 1, c)) {
        continue;
      }
      const Eigen::Vector2d du = 0.5 * (*rt - *l), dv = 0.5 * (*d - *u);
      const double density = std::sqrt(std::abs(du.x() * dv.y() - du.y() * dv.x()));
      EXPECT_NEAR(map.density.at<float>(r, c), density, 0.01 * density + 0.01);
      ++densities;
    }
  }
  EXPECT_GT(compared, map.rows * map.cols / 2);
  EXPECT_GT(densities, 1000);
}

TEST_F(IpmSynthTest, HomographyMapsMarkingCornersWithinHalfPixel) {
  const Calibration calib = LoadCalibration(kSource / "calib/synth/test.yaml");
  const auto camera = LoadCameraModel(calib, traversal(), "");
  const SynthGroundTruth gt = LoadSynthGroundTruth(traversal());
  const Eigen::Matrix3d h =
      ImageFromBev(*camera, calib.VehicleFromCamera(), gt.road_plane, calib.grid);
  const SynthWorld& world = gt.scene->world();
  const Pose vehicle_from_world = gt.world_from_vehicle[0].inverse();
  const Pose road_from_vehicle = gt.road_plane.RoadFromVehicle();
  int corners = 0;
  for (const RoadMarking& marking : world.markings()) {
    if (!marking.paint || marking.shape != RoadMarking::Shape::kRect) continue;
    for (const float s : {marking.s_min, marking.s_max}) {
      for (const float d : {marking.d_min, marking.d_max}) {
        const Eigen::Vector2d xy = world.road().Point(s, d);
        const Eigen::Vector3d p_world(xy.x(), xy.y(), world.SurfaceZ(xy.x(), xy.y()));
        const Eigen::Vector3d p_vehicle = vehicle_from_world * p_world;
        const Eigen::Vector3d p_road = road_from_vehicle * p_vehicle;
        const Eigen::Vector2d rc = calib.grid.CellOf(p_road.x(), p_road.y());
        if (rc.x() < 0 || rc.y() < 0 || rc.x() > calib.grid.rows() - 1 ||
            rc.y() > calib.grid.cols() - 1) {
          continue;
        }
        EXPECT_NEAR(p_road.z(), 0.0, 1e-6);  // the true plane holds the marking
        const Eigen::Vector3d q = h * Eigen::Vector3d(rc.y(), rc.x(), 1);
        const auto expected = gt.scene->camera().ProjectToUndistorted(p_vehicle);
        ASSERT_TRUE(expected.has_value());
        EXPECT_LT((q.head<2>() / q.z() - *expected).norm(), 0.5) << marking.name;
        ++corners;
      }
    }
  }
  EXPECT_GE(corners, 4);
}

std::string RunBipm(const std::string& args, int* rc) {
  std::string output;
  *rc = testing::RunCommand(testing::BipmExecutable() + " " + args, &output);
  return output;
}

TEST_F(IpmSynthTest, CommandWritesFramesDeterministicallyAndSkipsBadOnes) {
  const fs::path out1 = dir_->path() / "out1", out2 = dir_->path() / "out2";
  const std::string calib = (kSource / "calib/synth/test.yaml").string();
  int rc = 0;
  std::string log = RunBipm("--threads 1 ipm " + traversal().string() + " --calib " + calib +
                                " --out " + out1.string() + " --no-progress",
                            &rc);
  ASSERT_EQ(rc, 0) << log;
  log = RunBipm("--threads 2 ipm " + traversal().string() + " --calib " + calib + " --out " +
                    out2.string() + " --no-progress",
                &rc);
  ASSERT_EQ(rc, 0) << log;
  const Traversal t = OpenTraversal(traversal());
  const CameraStream& stream = t.RequireCamera("stereo/centre");
  for (const int64_t ts : stream.timestamps) {
    for (const char* sub : {"ipm", "mask"}) {
      const fs::path a = out1 / sub / Concat(ts, ".png"), b = out2 / sub / Concat(ts, ".png");
      ASSERT_TRUE(fs::exists(a)) << a;
      EXPECT_EQ(ReadFileBytes(a), ReadFileBytes(b)) << a;
    }
  }
  const std::string csv = ReadFileToString(out1 / "homographies.csv");
  EXPECT_EQ(csv, ReadFileToString(out2 / "homographies.csv"));
  EXPECT_EQ(std::count(csv.begin(), csv.end(), '\n'),
            static_cast<long>(stream.timestamps.size()) + 1);
  EXPECT_EQ(csv.rfind("timestamp,h00,h01,h02,h10,h11,h12,h20,h21,h22\n", 0), 0u);
  EXPECT_TRUE(fs::exists(out1 / "ipm.yaml"));
  EXPECT_TRUE(fs::exists(out1 / "density.png"));
  const cv::Mat ipm0 = cv::imread((out1 / "ipm" / Concat(stream.timestamps[0], ".png")).string());
  EXPECT_EQ(ipm0.rows, 128);
  EXPECT_EQ(ipm0.cols, 64);

  // The CSV's homography is ImageFromBev's, row-major.
  const Calibration c = LoadCalibration(calib);
  const auto camera = LoadCameraModel(c, traversal(), "");
  const Eigen::Matrix3d h = ImageFromBev(*camera, c.VehicleFromCamera(), c.road_plane, c.grid);
  const std::string first_row = SplitString(csv, '\n')[1];
  const std::vector<std::string> fields = SplitString(first_row, ',');
  ASSERT_EQ(fields.size(), 10u);
  for (int k = 0; k < 9; ++k) {
    double value = 0;
    ASSERT_TRUE(ParseDouble(fields[k + 1], &value));
    EXPECT_NEAR(value, h(k / 3, k % 3), 1e-9 * std::max(1.0, std::abs(h(k / 3, k % 3))));
  }

  // A truncated frame is reported and skipped; the others are written.
  const fs::path broken = dir_->path() / "broken";
  fs::copy(traversal(), broken, fs::copy_options::recursive);
  const fs::path bad_png = broken / "stereo/centre" / Concat(stream.timestamps[2], ".png");
  fs::resize_file(bad_png, 40);
  const fs::path out3 = dir_->path() / "out3";
  log = RunBipm("ipm " + broken.string() + " --calib " + calib + " --out " + out3.string() +
                    " --no-progress --every 1 --set road_plane.pitch=-0.05",
                &rc);
  ASSERT_EQ(rc, 0) << log;
  EXPECT_NE(log.find(Concat(stream.timestamps[2])), std::string::npos) << log;
  EXPECT_FALSE(fs::exists(out3 / "ipm" / Concat(stream.timestamps[2], ".png")));
  EXPECT_TRUE(fs::exists(out3 / "ipm" / Concat(stream.timestamps[3], ".png")));
  const std::string csv3 = ReadFileToString(out3 / "homographies.csv");
  EXPECT_EQ(std::count(csv3.begin(), csv3.end(), '\n'),
            static_cast<long>(stream.timestamps.size()));
  EXPECT_NE(ReadFileToString(out3 / "ipm.yaml").find("road_plane.pitch=-0.05"), std::string::npos);

  // --print-homography alone prints and writes nothing.
  log = RunBipm("ipm " + traversal().string() + " --calib " + calib + " --print-homography", &rc);
  ASSERT_EQ(rc, 0) << log;
  EXPECT_NE(log.find("image_from_bev"), std::string::npos) << log;
  // Bad inputs are errors with a message, not crashes.
  log = RunBipm("ipm " + traversal().string() + " --calib " + calib + " --out " +
                    (dir_->path() / "o4").string() + " --set road_plane.nope=1",
                &rc);
  EXPECT_EQ(rc, 1) << log;
  EXPECT_NE(log.find("unknown key"), std::string::npos) << log;
  log = RunBipm("ipm " + (dir_->path() / "missing").string() + " --calib " + calib + " --out " +
                    (dir_->path() / "o5").string(),
                &rc);
  EXPECT_EQ(rc, 1) << log;
}

}  // namespace
}  // namespace bipm
