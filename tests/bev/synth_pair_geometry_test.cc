// Issue 16: with exact VO the pose refinement still moves the views of a
// label by a few cm, as a range-scale error of the road geometry would. These
// tests pin down that the geometry a label builder relies on is exact on
// synth traversals, so that such offsets cannot come from it: a road point of
// frame i's plane, mapped into frame j through the written VO, the written
// LUT and the shipped calibration, lands where the renderer's camera sees
// that world point; and the renderer draws road markings at their true range
// in every frame (docs/pairs.md, "Pose refinement").
#include <gtest/gtest.h>

#include <cmath>
#include <opencv2/imgproc.hpp>

#include "bev/calibration.h"
#include "bev/homography.h"
#include "camera/sdk_model.h"
#include "core/error.h"
#include "robotcar/vo.h"
#include "synth/robotcar_writer.h"
#include "synth/scene.h"
#include "testing/test_util.h"

namespace bipm {
namespace {

const fs::path kSourceDir(BIPM_SOURCE_DIR);

TEST(SynthPairGeometry, ShippedCalibrationsHoldTheTruePlane) {
  for (const char* preset : {"test", "demo"}) {
    const SynthScene scene(SynthPreset(preset));
    const Calibration calib =
        LoadCalibration(kSourceDir / "calib/synth" / (std::string(preset) + ".yaml"));
    EXPECT_DOUBLE_EQ(calib.road_plane.height, scene.road_plane().height) << preset;
    EXPECT_DOUBLE_EQ(calib.road_plane.pitch, scene.road_plane().pitch) << preset;
    EXPECT_DOUBLE_EQ(calib.road_plane.roll, scene.road_plane().roll) << preset;
    EXPECT_TRUE(calib.VehicleFromCamera().isApprox(Pose::Identity(), 1e-15)) << preset;
  }
}

// For j - i up to 80 frames (40 m, through the curve, the stop and the lane
// change): bipm's chain (VO read back from vo.csv, calib/synth/test.yaml,
// the SDK model files as written) against the renderer's own projection of
// the world point. Measured: at most 2e-4 px over 4800 points; a calibration
// 0.5 % too low (a 0.5 % range error) is 0.5 px off at 4 m already.
TEST(SynthPairGeometry, RoadPointsOfFrameIMapIntoFrameJWhereTheRendererSeesThem) {
  SynthOptions options = SynthPreset("test");
  options.drive.frames = 160;
  options.objects.count = 0;
  const SynthScene scene(options);
  testing::TempDir dir("bipm_pair_geometry");
  WriteVoCsv(dir.path() / "vo.csv", scene);
  WriteSdkModelFiles(dir.path(), "stereo_narrow_left", scene.camera());
  const VoData vo = ReadVo(dir.path() / "vo.csv");
  ASSERT_TRUE(vo.problems.empty());
  const auto lut = LoadSdkCameraModel(dir.path(), "stereo_narrow_left", options.camera.width,
                                      options.camera.height);
  const Calibration calib = LoadCalibration(kSourceDir / "calib/synth/test.yaml");
  const auto& ts = scene.timestamps();
  const double w = options.camera.width, h = options.camera.height;
  int checked = 0;
  double worst_px = 0;
  std::string worst_at;
  for (int i : {3, 40, 79}) {
    const Pose world_from_i = scene.FrameWorldFromVehicle(i);
    for (int dj : {1, 2, 5, 10, 20, 40, 80}) {
      const int j = i + dj;
      const Pose world_from_j = scene.FrameWorldFromVehicle(j);
      const auto j_from_i = vo.trajectory.Relative(ts[j], ts[i]);
      ASSERT_TRUE(j_from_i);
      const Pose true_j_from_i = world_from_j.inverse() * world_from_i;
      EXPECT_LT((j_from_i->translation() - true_j_from_i.translation()).norm(), 1e-6);
      const Pose image_from_road =
          ImageJFromRoadI(*lut, calib.VehicleFromCamera(), calib.road_plane, *j_from_i);
      for (double x = 4.0; x <= 64.0; x += 2.0) {
        for (double y = -5.0; y <= 5.0; y += 1.25) {
          const Eigen::Vector3d p_road(x, y, 0.0);
          // The world point: on the rendered (flat) road surface.
          const Eigen::Vector3d p_world =
              world_from_i * (scene.road_plane().VehicleFromRoad() * p_road);
          ASSERT_NEAR(p_world.z(), scene.world().SurfaceZ(p_world.x(), p_world.y()), 1e-9);
          const auto rendered = scene.camera().ProjectToRaw(world_from_j.inverse() * p_world);
          if (!rendered || rendered->x() < 0 || rendered->y() < 0 || rendered->x() > w - 1 ||
              rendered->y() > h - 1) {
            continue;
          }
          const Eigen::Vector3d q = lut->K() * (image_from_road * p_road);
          ASSERT_GT(q.z(), 0.0);
          const auto mapped = lut->UndistortedToRaw(q.head<2>() / q.z());
          if (!mapped) continue;  // outside the undistorted frame
          const double error = (*mapped - *rendered).norm();
          if (error > worst_px) {
            worst_px = error;
            worst_at = Concat("i ", i, " j ", j, " road (", x, ", ", y, ")");
          }
          ++checked;
        }
      }
    }
  }
  EXPECT_GT(checked, 500);
  EXPECT_LT(worst_px, 2e-3) << worst_at;
  RecordProperty("checked", checked);
  RecordProperty("worst_px", std::to_string(worst_px));
}

// Rendered images: the v-centroid of a transverse bar (0.3 m along the road,
// 4 m across) against the area centroid of its exact projection, in frame 0
// and in frame 8 (4 m on), converted to a range error. Measured: at most
// 0.02 % of the range at 6-16 m, against the 0.4-0.5 % of issue 16.
TEST(SynthPairGeometry, RenderedBarsSitAtTheirTrueRangeInEveryFrame) {
  SynthOptions o = SynthPreset("test");
  o.camera.width = 640;
  o.camera.height = 480;
  o.road.texture_contrast = 0;
  o.road.curve_radius = 10000;  // straight ahead
  o.sensor.read_noise = 0;
  o.sensor.shot_noise = 0;
  o.sensor.vignetting = 0;
  o.lighting.fog_distance = 0;
  o.lighting.exposure_jitter = 0;
  o.bonnet.enabled = false;
  o.objects.count = 0;
  SynthScene scene(o);
  const RoadCentreline& road = scene.world().road();
  const double d0 = scene.DriveD(0.0), along = 0.3, half_width = 2.0;
  const double background = 255.0 * o.road.asphalt_albedo;
  double worst_share = 0;
  for (int frame : {0, 8}) {
    const Pose world_from_vehicle = scene.FrameWorldFromVehicle(frame);
    const Pose vehicle_from_world = world_from_vehicle.inverse();
    const double s_frame = scene.DriveS(scene.TimeOf(scene.timestamps()[frame]));
    for (double range : {6.0, 8.0, 10.0, 12.0, 14.0, 16.0}) {
      const double s = s_frame + range;
      RoadMarking bar;
      bar.s_min = static_cast<float>(s - along / 2);
      bar.s_max = static_cast<float>(s + along / 2);
      bar.d_min = static_cast<float>(d0 - half_width);
      bar.d_max = static_cast<float>(d0 + half_width);
      bar.colour_bgr = {0.9f, 0.9f, 0.9f};
      scene.mutable_world().SetMarkings({bar});
      RenderedFrame rendered;
      scene.RenderFrame(frame, &rendered, true);
      cv::Mat grey;
      cv::cvtColor(rendered.bgr, grey, cv::COLOR_BGR2GRAY);
      grey.convertTo(grey, CV_32F);
      auto project = [&](double ss, double dd) {
        const Eigen::Vector2d p = road.Point(ss, dd);
        return *scene.camera().ProjectToRaw(vehicle_from_world * Eigen::Vector3d(p.x(), p.y(), 0));
      };
      // Expected: area centroid of the bar's image (dense samples weighted by
      // the image area they cover).
      const int n = 120;
      double sw = 0, sv = 0, lo_u = 1e9, hi_u = -1e9, lo_v = 1e9, hi_v = -1e9;
      for (int a = 0; a < n; ++a) {
        for (int b = 0; b < n; ++b) {
          const double ss = s - along / 2 + (a + 0.5) * along / n;
          const double dd = d0 - half_width + (b + 0.5) * 2 * half_width / n;
          const Eigen::Vector2d c = project(ss, dd);
          const Eigen::Vector2d ds = (project(ss + 1e-4, dd) - project(ss - 1e-4, dd)) / 2e-4;
          const Eigen::Vector2d dd_ = (project(ss, dd + 1e-4) - project(ss, dd - 1e-4)) / 2e-4;
          const double area = std::abs(ds.x() * dd_.y() - ds.y() * dd_.x());
          sw += area;
          sv += area * c.y();
          lo_u = std::min(lo_u, c.x());
          hi_u = std::max(hi_u, c.x());
          lo_v = std::min(lo_v, c.y());
          hi_v = std::max(hi_v, c.y());
        }
      }
      const double expected_v = sv / sw;
      const int u0 = static_cast<int>(lo_u) - 3, u1 = static_cast<int>(hi_u) + 4;
      const int v0 = static_cast<int>(lo_v) - 3, v1 = static_cast<int>(hi_v) + 4;
      ASSERT_TRUE(u0 >= 0 && v0 >= 0 && u1 < grey.cols && v1 < grey.rows);
      double mw = 0, mv = 0;
      for (int v = v0; v <= v1; ++v) {
        for (int u = u0; u <= u1; ++u) {
          const double weight = grey.at<float>(v, u) - background;
          mw += weight;
          mv += weight * v;
        }
      }
      ASSERT_GT(mw, 100.0);
      const double dv_per_m = (project(s + 0.01, d0).y() - project(s - 0.01, d0).y()) / 0.02;
      const double range_error = (mv / mw - expected_v) / dv_per_m;
      EXPECT_LT(std::abs(range_error), 1e-3 * range)
          << "frame " << frame << " range " << range << ": " << range_error << " m";
      worst_share = std::max(worst_share, std::abs(range_error) / range);
    }
  }
  RecordProperty("worst_range_error_share", std::to_string(worst_share));
}

}  // namespace
}  // namespace bipm
