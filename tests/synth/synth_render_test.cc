// Rendering: geometric exactness through the written LUT, colour through the
// Bayer mosaic, objects, determinism across thread counts.
#include <gtest/gtest.h>

#include <cmath>
#include <opencv2/imgproc.hpp>

#include "camera/sdk_model.h"
#include "core/parallel.h"
#include "synth/ground_truth.h"
#include "synth/robotcar_writer.h"
#include "synth/scene.h"
#include "testing/test_util.h"

namespace bipm {
namespace {

// A clean scene: flat asphalt, no noise, no haze, no vignetting, no bonnet.
SynthOptions CleanOptions() {
  SynthOptions o = SynthPreset("test");
  o.road.texture_contrast = 0;
  o.sensor.read_noise = 0;
  o.sensor.shot_noise = 0;
  o.sensor.vignetting = 0;
  o.lighting.fog_distance = 0;
  o.bonnet.enabled = false;
  return o;
}

RoadMarking Square(double s, double d, double side, const Eigen::Vector3f& colour) {
  RoadMarking m;
  m.s_min = static_cast<float>(s - side / 2);
  m.s_max = static_cast<float>(s + side / 2);
  m.d_min = static_cast<float>(d - side / 2);
  m.d_max = static_cast<float>(d + side / 2);
  m.colour_bgr = colour;
  return m;
}

// Area centroid of a simple polygon (shoelace).
Eigen::Vector2d PolygonCentroid(const std::vector<Eigen::Vector2d>& p) {
  double area = 0, cx = 0, cy = 0;
  for (size_t i = 0; i < p.size(); ++i) {
    const Eigen::Vector2d& a = p[i];
    const Eigen::Vector2d& b = p[(i + 1) % p.size()];
    const double cross = a.x() * b.y() - b.x() * a.y();
    area += cross;
    cx += (a.x() + b.x()) * cross;
    cy += (a.y() + b.y()) * cross;
  }
  return {cx / (3 * area), cy / (3 * area)};
}

TEST(SynthRender, MarkingsLandWhereTheTruePlaneAndWrittenLutProjectThem) {
  SynthOptions o = CleanOptions();
  o.camera.width = 640;
  o.camera.height = 480;
  o.road.curve_radius = 10000;  // a straight road ahead of frame 0
  SynthScene scene(o);
  // Squares at (s, d0 + y) in road coordinates, d0 = the vehicle's lane at frame 0.
  const double d0 = scene.DriveD(0.0);
  const std::vector<Eigen::Vector2d> targets = {
      {7.0, 0.0}, {9.0, -2.4}, {9.0, 2.6}, {15.0, 0.8}, {6.0, -1.7}};
  const double side = 0.6;
  std::vector<RoadMarking> squares;
  for (const auto& t : targets)
    squares.push_back(Square(t.x(), t.y() + d0, side, {0.9f, 0.9f, 0.9f}));
  scene.mutable_world().SetMarkings(squares);
  RenderedFrame frame;
  scene.RenderFrame(0, &frame);

  // Undistort with the LUT as written to disk, like any SDK user would.
  testing::TempDir dir;
  WriteSdkModelFiles(dir.path(), "stereo_narrow_left", scene.camera());
  const auto lut_camera =
      LoadSdkCameraModel(dir.path(), "stereo_narrow_left", o.camera.width, o.camera.height);
  cv::Mat bgr, grey, undistorted;
  cv::cvtColor(frame.mosaic, bgr,
               cv::COLOR_BayerGR2BGR);  // OpenCV's name for GBRG (see the demosaic test)
  cv::cvtColor(bgr, grey, cv::COLOR_BGR2GRAY);
  grey.convertTo(grey, CV_32F);
  undistorted = lut_camera->Undistort(grey);

  const Pose vehicle_from_world = scene.FrameWorldFromVehicle(0).inverse();
  const double background = 255.0 * o.road.asphalt_albedo;
  for (const auto& t : targets) {
    std::vector<Eigen::Vector2d> corners;
    for (const auto& c : {Eigen::Vector2d(-1, -1), Eigen::Vector2d(1, -1), Eigen::Vector2d(1, 1),
                          Eigen::Vector2d(-1, 1)}) {
      // The square's corners on the road, exactly, in the world.
      const Eigen::Vector2d p =
          scene.world().road().Point(t.x() + c.x() * side / 2, d0 + t.y() + c.y() * side / 2);
      const auto px =
          lut_camera->ProjectToUndistorted(vehicle_from_world * Eigen::Vector3d(p.x(), p.y(), 0.0));
      ASSERT_TRUE(px);
      corners.push_back(*px);
    }
    const Eigen::Vector2d expected = PolygonCentroid(corners);
    // Intensity-weighted centroid above the background in a window around the square.
    double lo_u = 1e9, hi_u = -1e9, lo_v = 1e9, hi_v = -1e9;
    for (const auto& c : corners) {
      lo_u = std::min(lo_u, c.x());
      hi_u = std::max(hi_u, c.x());
      lo_v = std::min(lo_v, c.y());
      hi_v = std::max(hi_v, c.y());
    }
    const int u0 = static_cast<int>(lo_u) - 4, u1 = static_cast<int>(hi_u) + 5;
    const int v0 = static_cast<int>(lo_v) - 4, v1 = static_cast<int>(hi_v) + 5;
    ASSERT_TRUE(u0 >= 0 && v0 >= 0 && u1 < undistorted.cols && v1 < undistorted.rows);
    // Background level from the window's border (plain asphalt).
    double border = 0;
    int border_count = 0;
    for (int v = v0; v <= v1; ++v) {
      for (int u = u0; u <= u1; ++u) {
        if (u != u0 && u != u1 && v != v0 && v != v1) continue;
        border += undistorted.at<float>(v, u);
        ++border_count;
      }
    }
    EXPECT_NEAR(border / border_count, background, 3.0);
    const double level = border / border_count;
    double sw = 0, su = 0, sv = 0;
    for (int v = v0; v <= v1; ++v) {
      for (int u = u0; u <= u1; ++u) {
        const double weight = undistorted.at<float>(v, u) - level;
        sw += weight;
        su += weight * u;
        sv += weight * v;
      }
    }
    ASSERT_GT(sw, 100.0);
    const Eigen::Vector2d measured(su / sw, sv / sw);
    EXPECT_LT((measured - expected).norm(), 0.5)
        << "target " << t.transpose() << " expected " << expected.transpose() << " measured "
        << measured.transpose();
    // Measured 0.24-0.30 px with an assumed background; the border estimate does better.
    EXPECT_LT((measured - expected).norm(), 0.3) << "target " << t.transpose();
  }
}

// Intensity-weighted centroid above the background of the blob inside the
// corners' bounding box (+4 px); the background is the window border's mean.
Eigen::Vector2d BlobCentroid(const cv::Mat& grey, const std::vector<Eigen::Vector2d>& corners,
                             double* border_level) {
  double lo_u = 1e9, hi_u = -1e9, lo_v = 1e9, hi_v = -1e9;
  for (const auto& c : corners) {
    lo_u = std::min(lo_u, c.x());
    hi_u = std::max(hi_u, c.x());
    lo_v = std::min(lo_v, c.y());
    hi_v = std::max(hi_v, c.y());
  }
  const int u0 = static_cast<int>(lo_u) - 4, u1 = static_cast<int>(hi_u) + 5;
  const int v0 = static_cast<int>(lo_v) - 4, v1 = static_cast<int>(hi_v) + 5;
  EXPECT_TRUE(u0 >= 0 && v0 >= 0 && u1 < grey.cols && v1 < grey.rows);
  if (!(u0 >= 0 && v0 >= 0 && u1 < grey.cols && v1 < grey.rows)) return {-1e9, -1e9};
  double border = 0;
  int border_count = 0;
  for (int v = v0; v <= v1; ++v) {
    for (int u = u0; u <= u1; ++u) {
      if (u != u0 && u != u1 && v != v0 && v != v1) continue;
      border += grey.at<float>(v, u);
      ++border_count;
    }
  }
  const double level = border / border_count;
  *border_level = level;
  double sw = 0, su = 0, sv = 0;
  for (int v = v0; v <= v1; ++v) {
    for (int u = u0; u <= u1; ++u) {
      const double weight = grey.at<float>(v, u) - level;
      sw += weight;
      su += weight * u;
      sv += weight * v;
    }
  }
  EXPECT_GT(sw, 100.0);
  return {su / sw, sv / sw};
}

struct IpmErrors {
  double planar_near = 0, planar_far = 0, true_near = 0, true_far = 0;
};

// Renders frame 0 of the scene with the given markings and compares two
// inverse perspective mappings of it with the ground-truth BEV (mean absolute
// grey error): the planar one (every cell on frame 0's road plane) and one
// through the true surface point under each cell. "near" = 4 m to just before
// `slope_start`, "far" = 10 m to 16 m ahead.
IpmErrors PlanarAndTrueSurfaceIpmErrors(SynthScene* scene, const std::vector<RoadMarking>& marks,
                                        double slope_start) {
  scene->mutable_world().SetMarkings(marks);
  RenderedFrame frame;
  scene->RenderFrame(0, &frame, true);
  SynthGroundTruth gt;
  gt.scene = std::shared_ptr<const SynthScene>(scene, [](const SynthScene*) {});
  gt.timestamps = {scene->timestamps()[0]};
  gt.world_from_vehicle = {scene->FrameWorldFromVehicle(0)};
  gt.road_plane = scene->road_plane();
  BevGrid grid;
  grid.x_min = 4.0;
  grid.x_max = 16.0;
  grid.y_min = -2.4;
  grid.y_max = 2.4;
  grid.resolution = 0.05;
  const cv::Mat truth = RenderGroundTruthBev(gt, 0, gt.road_plane, grid, 2);
  const Pose world_from_road = gt.world_from_vehicle[0] * gt.road_plane.VehicleFromRoad();
  const Pose vehicle_from_world = gt.world_from_vehicle[0].inverse();
  cv::Mat planar_x(grid.rows(), grid.cols(), CV_32F), planar_y = planar_x.clone();
  cv::Mat true_x = planar_x.clone(), true_y = planar_x.clone();
  for (int r = 0; r < grid.rows(); ++r) {
    for (int c = 0; c < grid.cols(); ++c) {
      const Eigen::Vector2d xy = grid.CellCenter(r, c);
      const Eigen::Vector3d w = world_from_road * Eigen::Vector3d(xy.x(), xy.y(), 0.0);
      const Eigen::Vector3d on_surface(w.x(), w.y(), scene->world().SurfaceZ(w.x(), w.y()));
      const auto planar = scene->camera().ProjectToRaw(vehicle_from_world * w);
      const auto truly = scene->camera().ProjectToRaw(vehicle_from_world * on_surface);
      EXPECT_TRUE(planar && truly);
      if (!planar || !truly) return {};
      planar_x.at<float>(r, c) = static_cast<float>(planar->x());
      planar_y.at<float>(r, c) = static_cast<float>(planar->y());
      true_x.at<float>(r, c) = static_cast<float>(truly->x());
      true_y.at<float>(r, c) = static_cast<float>(truly->y());
    }
  }
  cv::Mat planar_ipm, true_ipm, truth_grey;
  cv::remap(frame.bgr, planar_ipm, planar_x, planar_y, cv::INTER_LINEAR);
  cv::remap(frame.bgr, true_ipm, true_x, true_y, cv::INTER_LINEAR);
  cv::cvtColor(truth, truth_grey, cv::COLOR_BGR2GRAY);
  auto band_error = [&](const cv::Mat& ipm, double x_near, double x_far) {
    cv::Mat grey, diff;
    cv::cvtColor(ipm, grey, cv::COLOR_BGR2GRAY);
    // Rows whose cells lie between x_near and x_far.
    const int r0 = static_cast<int>(std::lround((grid.x_max - x_far) / grid.resolution));
    const int r1 = static_cast<int>(std::lround((grid.x_max - x_near) / grid.resolution));
    cv::absdiff(grey.rowRange(r0, r1), truth_grey.rowRange(r0, r1), diff);
    return cv::mean(diff)[0];
  };
  IpmErrors e;
  e.planar_near = band_error(planar_ipm, 4.0, slope_start - 0.3);
  e.planar_far = band_error(planar_ipm, 10.0, 16.0);
  e.true_near = band_error(true_ipm, 4.0, slope_start - 0.3);
  e.true_far = band_error(true_ipm, 10.0, 16.0);
  return e;
}

// The paper's failure case: a road that climbs ahead of the vehicle. The
// rendered image must show the TRUE surface (markings land where their 3-D
// points project), and a planar IPM of it must be wrong on the slope and
// right before it, measured against the ground-truth BEV.
TEST(SynthRender, SlopedSegmentShowsTheTrueSurfaceAndDefeatsPlanarIpm) {
  SynthOptions o = CleanOptions();
  o.camera.width = 640;
  o.camera.height = 480;
  o.road.curve_radius = 10000;  // straight ahead of frame 0
  o.road.slope = true;
  o.road.slope_grade = 0.12;
  o.road.slope_length = 30;  // 10 m ramps: grade 0.12 from 16 m to 26 m ahead
  const double slope_start = 6.0;
  o.road.slope_start_fraction = slope_start / SynthScene(o).world().layout().drive_length;
  SynthScene scene(o);
  const RoadCentreline& road = scene.world().road();
  ASSERT_EQ(road.Elevation(slope_start - 0.01), 0.0);
  ASSERT_LT(road.Elevation(16.0), -0.55);  // 0.6 m above the plane of frame 0
  const double d0 = scene.DriveD(0.0);
  const Pose vehicle_from_world = scene.FrameWorldFromVehicle(0).inverse();
  // The true 3-D surface point of road coordinates (s, d), in the vehicle frame.
  auto surface = [&](double s, double d, bool planar) {
    const Eigen::Vector2d p = road.Point(s, d);
    return vehicle_from_world * Eigen::Vector3d(p.x(), p.y(), planar ? 0.0 : road.Elevation(s));
  };

  // 1. Squares before the slope, on the ramp and on the full grade.
  const std::vector<Eigen::Vector2d> targets = {
      {4.5, 0.0}, {9.0, -1.2}, {11.0, 1.0}, {13.0, 0.0}, {15.5, -0.8}};
  const double side = 0.6;
  std::vector<RoadMarking> squares;
  for (const auto& t : targets)
    squares.push_back(Square(t.x(), t.y() + d0, side, {0.9f, 0.9f, 0.9f}));
  scene.mutable_world().SetMarkings(squares);
  RenderedFrame frame;
  scene.RenderFrame(0, &frame);
  testing::TempDir dir;
  WriteSdkModelFiles(dir.path(), "stereo_narrow_left", scene.camera());
  const auto lut_camera =
      LoadSdkCameraModel(dir.path(), "stereo_narrow_left", o.camera.width, o.camera.height);
  cv::Mat bgr, grey;
  cv::cvtColor(frame.mosaic, bgr, cv::COLOR_BayerGR2BGR);
  cv::cvtColor(bgr, grey, cv::COLOR_BGR2GRAY);
  grey.convertTo(grey, CV_32F);
  const cv::Mat undistorted = lut_camera->Undistort(grey);
  double max_planar_shift = 0;
  for (const auto& t : targets) {
    std::vector<Eigen::Vector2d> corners, planar_corners;
    for (const auto& c : {Eigen::Vector2d(-1, -1), Eigen::Vector2d(1, -1), Eigen::Vector2d(1, 1),
                          Eigen::Vector2d(-1, 1)}) {
      const double s = t.x() + c.x() * side / 2, d = d0 + t.y() + c.y() * side / 2;
      const auto px = lut_camera->ProjectToUndistorted(surface(s, d, false));
      const auto planar = lut_camera->ProjectToUndistorted(surface(s, d, true));
      ASSERT_TRUE(px && planar);
      corners.push_back(*px);
      planar_corners.push_back(*planar);
    }
    const Eigen::Vector2d expected = PolygonCentroid(corners);
    double level = 0;
    const Eigen::Vector2d measured = BlobCentroid(undistorted, corners, &level);
    EXPECT_NEAR(level, 255.0 * o.road.asphalt_albedo, 3.0);
    EXPECT_LT((measured - expected).norm(), 0.5)
        << "target " << t.transpose() << " expected " << expected.transpose() << " measured "
        << measured.transpose();
    // On the slope the flat-road projection is off (measured 1.4 px at 9 m,
    // 4.7 px at 11 m and more beyond): the 0.5 px check tells them apart.
    const double planar_shift = (PolygonCentroid(planar_corners) - expected).norm();
    if (t.x() - side / 2 > slope_start + 2.0) {
      EXPECT_GT(planar_shift, 1.0) << "target " << t.transpose();
      max_planar_shift = std::max(max_planar_shift, planar_shift);
    } else if (t.x() + side / 2 < slope_start) {
      EXPECT_LT(planar_shift, 1e-9);
    }
  }
  EXPECT_GT(max_planar_shift, 8.0);

  // 2. Planar IPM vs the ground-truth BEV on a checkerboard of 1 m squares,
  // with the same scene without the slope as the control: resampling blurs
  // the edges more with distance, so "right" is judged at equal distances.
  std::vector<RoadMarking> board;
  for (int i = 0; i < 30; ++i) {
    for (int j = -3; j < 3; ++j) {
      if ((i + j) % 2 != 0) continue;
      board.push_back(Square(2.5 + i, d0 + j + 0.5, 1.0, {0.9f, 0.9f, 0.9f}));
    }
  }
  SynthOptions flat_options = o;
  flat_options.road.slope = false;
  SynthScene flat(flat_options);
  const IpmErrors sloped = PlanarAndTrueSurfaceIpmErrors(&scene, board, slope_start);
  const IpmErrors control = PlanarAndTrueSurfaceIpmErrors(&flat, board, slope_start);
  std::printf(
      "checkerboard mean |IPM - GT| (grey levels), before the slope / on it: planar IPM %.1f / "
      "%.1f, true-surface IPM %.1f / %.1f; flat-road control %.1f / %.1f\n",
      sloped.planar_near, sloped.planar_far, sloped.true_near, sloped.true_far, control.planar_near,
      control.planar_far);
  // Before the slope the planar IPM is as right as on a flat road.
  EXPECT_NEAR(sloped.planar_near, control.planar_near, 0.5);
  // On the slope it is far worse than a flat road at the same distance...
  EXPECT_GT(sloped.planar_far, 4.0 * control.planar_far);
  EXPECT_GT(sloped.planar_far, 40.0);
  // ... while sampling the image at the TRUE surface points is as good as
  // the flat control: the rendered image is the true surface.
  EXPECT_LT(sloped.true_far, 1.5 * control.planar_far + 1.0);
  EXPECT_LT(std::abs(control.true_far - control.planar_far), 1e-9);
}

TEST(SynthRender, DemosaicingAFlatColourPatchReturnsTheColour) {
  SynthOptions o = CleanOptions();
  SynthScene scene(o);
  const Eigen::Vector3f colour(0.20f, 0.50f, 0.70f);  // BGR
  RoadMarking patch = Square(50.0, 0.0, 200.0, colour);
  scene.mutable_world().SetMarkings({patch});
  RenderedFrame frame;
  scene.RenderFrame(0, &frame, true);
  cv::Mat demosaiced;
  // OpenCV names Bayer codes after the 2x2 block starting at (1, 1): GBRG is COLOR_BayerGR.
  cv::cvtColor(frame.mosaic, demosaiced, cv::COLOR_BayerGR2BGR);
  const int v0 = static_cast<int>(0.65 * o.camera.height);
  int checked = 0;
  for (int v = v0; v < o.camera.height - 2; ++v) {
    for (int u = 2; u < o.camera.width - 2; ++u) {
      const cv::Vec3b px = demosaiced.at<cv::Vec3b>(v, u);
      for (int c = 0; c < 3; ++c) {
        ASSERT_NEAR(px[c], 255.0 * colour[c], 1.0) << "pixel " << u << "," << v << " channel " << c;
      }
      ++checked;
    }
  }
  EXPECT_GT(checked, 10000);
  // The wrong pattern swaps blue and red.
  cv::cvtColor(frame.mosaic, demosaiced, cv::COLOR_BayerBG2BGR);
  const cv::Vec3b wrong = demosaiced.at<cv::Vec3b>(o.camera.height - 10, o.camera.width / 2);
  EXPECT_GT(std::abs(wrong[0] - 255.0 * colour[0]), 20.0);
  // The mosaic is the BGR rendering sampled on the GBRG pattern.
  for (int v = 0; v < 4; ++v) {
    for (int u = 0; u < 4; ++u) {
      const int channel = v % 2 == 0 ? (u % 2 == 0 ? 1 : 0) : (u % 2 == 0 ? 2 : 1);
      EXPECT_EQ(frame.mosaic.at<uint8_t>(o.camera.height - 1 - 3 + v, u),
                frame.bgr.at<cv::Vec3b>(o.camera.height - 1 - 3 + v, u)[channel]);
    }
  }
}

// The noise-free image (gt/rgb/, the truth of demosaicing) changes nothing in
// the mosaic, differs from the noisy image by the sensor noise only, and is
// the noisy image itself when the sensor has no noise.
TEST(SynthRender, CleanImageIsTheMosaicWithoutItsNoise) {
  SynthOptions o = SynthPreset("test");
  const SynthScene scene(o);
  RenderedFrame plain, with_clean;
  scene.RenderFrame(10, &plain);
  scene.RenderFrame(10, &with_clean, true, true);
  ASSERT_EQ(with_clean.clean_bgr.type(), CV_8UC3);
  EXPECT_EQ(cv::norm(plain.mosaic, with_clean.mosaic, cv::NORM_INF), 0.0);
  cv::Mat noise;
  cv::subtract(with_clean.bgr, with_clean.clean_bgr, noise, cv::noArray(), CV_32F);
  cv::Scalar mean, stddev;
  cv::meanStdDev(noise.reshape(1), mean, stddev);
  EXPECT_NEAR(mean[0], 0.0, 0.2);
  EXPECT_GT(stddev[0], 0.8);  // read noise 1.0 plus shot noise
  EXPECT_LT(stddev[0], 6.0);
  o.sensor.read_noise = 0;
  o.sensor.shot_noise = 0;
  const SynthScene quiet(o);
  RenderedFrame q;
  quiet.RenderFrame(10, &q, true, true);
  EXPECT_EQ(cv::norm(q.bgr, q.clean_bgr, cv::NORM_INF), 0.0);
}

TEST(SynthRender, SameSeedSameBytesWithOneAndTwoThreads) {
  SynthOptions o = SynthPreset("test");
  o.objects.count = 5;
  o.lighting.exposure_jitter = 0.1;
  const SynthScene scene(o);
  SetThreadCount(1);
  RenderedFrame a;
  scene.RenderFrame(20, &a, true);
  SetThreadCount(2);
  RenderedFrame b;
  scene.RenderFrame(20, &b, true);
  SetThreadCount(0);
  EXPECT_EQ(cv::norm(a.mosaic, b.mosaic, cv::NORM_INF), 0.0);
  EXPECT_EQ(cv::norm(a.bgr, b.bgr, cv::NORM_INF), 0.0);
  EXPECT_EQ(cv::norm(a.object_mask, b.object_mask, cv::NORM_INF), 0.0);
  // A different seed gives different noise.
  o.seed = 2;
  const SynthScene other(o);
  RenderedFrame c;
  other.RenderFrame(20, &c);
  EXPECT_GT(cv::norm(a.mosaic, c.mosaic, cv::NORM_L1), 0.0);
}

TEST(SynthRender, ObjectsOccludeTheRoadAndAreMasked) {
  SynthOptions o = CleanOptions();
  o.objects.count = 1;  // a car ahead in the inner lane
  const SynthScene scene(o);
  RenderedFrame frame;
  scene.RenderFrame(0, &frame, true);
  const ObjectBox box = scene.ObjectsAt(0.0).at(0);
  const Pose vehicle_from_object = scene.FrameWorldFromVehicle(0).inverse() * box.world_from_object;
  const Eigen::Vector3d centre = vehicle_from_object * Eigen::Vector3d(0, 0, -box.half_size.z());
  ASSERT_GT(centre.x(), 5.0);
  const auto px = scene.camera().ProjectToRaw(centre);
  ASSERT_TRUE(px);
  const int u = static_cast<int>(std::lround(px->x())), v = static_cast<int>(std::lround(px->y()));
  EXPECT_EQ(frame.object_mask.at<uint8_t>(v, u), 255);
  // Mask area matches the projected box roughly; elsewhere zero.
  const int area = cv::countNonZero(frame.object_mask);
  EXPECT_GT(area, 20);
  EXPECT_LT(area, o.camera.width * o.camera.height / 4);
  EXPECT_EQ(frame.object_mask.at<uint8_t>(o.camera.height - 5, 5), 0);
}

// Pixels near an object take the general per-ray path, the others the flat
// road's precomputed level table: away from the object's own pixels the two
// must give the same image (same noise, same geometry).
TEST(SynthRender, LevelTableAndPerRayPathsAgree) {
  SynthOptions with = SynthPreset("test");
  with.objects.count = 1;  // the car ahead: its box's image rectangle is rendered per ray
  SynthOptions without = with;
  without.objects.count = 0;
  const SynthScene a(with), b(without);
  for (const size_t frame : {size_t{0}, size_t{30}}) {
    RenderedFrame fa, fb;
    a.RenderFrame(frame, &fa, true);
    b.RenderFrame(frame, &fb, true);
    ASSERT_GT(cv::countNonZero(fa.object_mask), 20) << frame;
    EXPECT_EQ(cv::countNonZero(fb.object_mask), 0);
    cv::Mat diff;
    cv::absdiff(fa.bgr, fb.bgr, diff);
    diff.setTo(cv::Scalar::all(0), fa.object_mask);
    diff = diff.reshape(1);
    // Rounding of the two paths' float arithmetic may move an 8-bit level by
    // one, or flip a sub-sample lying within micrometres of a marking edge.
    EXPECT_LT(cv::countNonZero(diff > 1), 1e-4 * diff.total()) << frame;
    EXPECT_LT(cv::mean(diff)[0], 0.01) << frame;
  }
}

TEST(SynthRender, NightIsDarkWithLitRoadAheadAndBonnetIsVisible) {
  SynthOptions o = SynthPreset("test");
  SynthOptions night = o;
  night.lighting.night = true;
  const SynthScene day_scene(o), night_scene(night);
  RenderedFrame day, dark;
  day_scene.RenderFrame(5, &day);
  night_scene.RenderFrame(5, &dark);
  EXPECT_LT(cv::mean(dark.mosaic)[0], 0.5 * cv::mean(day.mosaic)[0]);
  // Sky is nearly black at night; the road just ahead is lit.
  EXPECT_LT(cv::mean(dark.mosaic(cv::Rect(0, 0, o.camera.width, 20)))[0], 12.0);
  const cv::Mat bonnet = day_scene.BonnetMask();
  const int bonnet_pixels = cv::countNonZero(bonnet);
  EXPECT_GT(bonnet_pixels, o.camera.width * 3);
  EXPECT_LT(bonnet_pixels, o.camera.width * o.camera.height / 5);
  EXPECT_EQ(bonnet.at<uint8_t>(o.camera.height - 1, o.camera.width / 2), 255);
  EXPECT_EQ(bonnet.at<uint8_t>(0, o.camera.width / 2), 0);
}

TEST(SynthRender, SuddenIlluminationChangeAndExposureRecovery) {
  SynthOptions o = SynthPreset("test");
  o.lighting.sudden_change_gain = 0.5;
  o.lighting.adaptation_frames = 4;
  const SynthScene scene(o);
  const size_t change =
      static_cast<size_t>(std::ceil(o.lighting.sudden_change_fraction * o.drive.frames));
  EXPECT_NEAR(scene.FrameBrightness(change - 1), 1.0, 1e-12);
  EXPECT_LT(scene.FrameBrightness(change), 0.6);
  EXPECT_GT(scene.FrameBrightness(change + 20), 0.95);
}

}  // namespace
}  // namespace bipm
