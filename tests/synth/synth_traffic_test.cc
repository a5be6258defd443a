// Random traffic of the synthetic traversal and the exact free share of BEV
// cells over a label's views.
#include <gtest/gtest.h>

#include <cmath>
#include <map>
#include <set>
#include <sstream>

#include "core/error.h"
#include "synth/ground_truth.h"
#include "synth/scene.h"
#include "synth/synth_options.h"

namespace bipm {
namespace {

using Kind = SynthObject::Kind;
using Motion = SynthObject::Motion;

SynthOptions Traffic(uint64_t seed, int count = 8) {
  SynthOptions o = SynthPreset("demo");
  o.seed = seed;
  o.objects.count = count;
  o.objects.traffic = "random";
  return o;
}

std::string Describe(const std::vector<SynthObject>& objects) {
  std::ostringstream out;
  out.precision(17);
  for (const SynthObject& o : objects) {
    out << static_cast<int>(o.kind) << " " << static_cast<int>(o.motion) << " " << o.s0 << " "
        << o.d0 << " " << o.vs << " " << o.vd << " " << o.length << " " << o.width << " "
        << o.height << " " << o.colour_bgr.transpose() << "\n";
  }
  return out.str();
}

// Corners (world x, y) of a rectangle: centre, unit axes, half sizes.
std::vector<Eigen::Vector2d> Corners(const Eigen::Vector2d& centre, const Eigen::Vector2d& ax,
                                     double front, double rear, double half_width) {
  const Eigen::Vector2d ay(-ax.y(), ax.x());
  return {centre + front * ax + half_width * ay, centre + front * ax - half_width * ay,
          centre + rear * ax - half_width * ay, centre + rear * ax + half_width * ay};
}

// Separating-axis test of two convex quadrilaterals.
bool Intersect(const std::vector<Eigen::Vector2d>& a, const std::vector<Eigen::Vector2d>& b) {
  for (const auto* poly : {&a, &b}) {
    for (size_t i = 0; i < 4; ++i) {
      const Eigen::Vector2d e = (*poly)[(i + 1) % 4] - (*poly)[i];
      const Eigen::Vector2d n(-e.y(), e.x());
      double amin = 1e300, amax = -1e300, bmin = 1e300, bmax = -1e300;
      for (const auto& p : a) amin = std::min(amin, n.dot(p)), amax = std::max(amax, n.dot(p));
      for (const auto& p : b) bmin = std::min(bmin, n.dot(p)), bmax = std::max(bmax, n.dot(p));
      if (amax < bmin || bmax < amin) return false;
    }
  }
  return true;
}

TEST(SynthTraffic, RandomTrafficIsDeterministicPerSeedAndDiffersBetweenSeeds) {
  const SynthScene a(Traffic(4)), b(Traffic(4)), c(Traffic(5));
  ASSERT_FALSE(a.objects().empty());
  EXPECT_EQ(Describe(a.objects()), Describe(b.objects()));
  EXPECT_NE(Describe(a.objects()), Describe(c.objects()));
  // The scripted story stays the default and is not random traffic.
  SynthOptions story = SynthPreset("dynamic");
  EXPECT_EQ(story.objects.traffic, "story");
  const SynthScene s(story);
  ASSERT_EQ(s.objects().size(), 8u);
  for (const SynthObject& o : s.objects()) EXPECT_EQ(o.motion, Motion::kStory);
  SynthOptions bad = Traffic(1);
  bad.objects.traffic = "chaos";
  EXPECT_THROW(bad.Validate(), Error);
  // Round trip through synth.yaml.
  const SynthOptions back = SynthOptionsFromYaml(SynthOptionsToYaml(Traffic(9)), "mem.yaml");
  EXPECT_EQ(back.objects.traffic, "random");
  EXPECT_EQ(Describe(SynthScene(back).objects()), Describe(SynthScene(Traffic(9)).objects()));
}

TEST(SynthTraffic, EveryKindAndDirectionOccursAndSizesArePlausible) {
  std::map<Kind, int> kinds;
  std::map<Motion, int> motions;
  std::set<size_t> counts;
  const double camera_height = SynthPreset("demo").mount.height;
  const double v_ego =
      std::max(SynthPreset("demo").drive.speed_start, SynthPreset("demo").drive.speed_end);
  for (uint64_t seed = 1; seed <= 10; ++seed) {
    const SynthScene scene(Traffic(seed));
    const auto& objects = scene.objects();
    EXPECT_GE(objects.size(), 4u);
    EXPECT_LE(objects.size(), 12u);
    counts.insert(objects.size());
    for (const SynthObject& o : objects) {
      ++kinds[o.kind];
      ++motions[o.motion];
      switch (o.kind) {
        case Kind::kVan:
          EXPECT_GT(o.height, camera_height + 0.5);
          EXPECT_GE(o.length, 5.0);
          break;
        case Kind::kBus:
          EXPECT_GT(o.height, camera_height + 1.2);
          EXPECT_GE(o.length, 10.0);
          break;
        case Kind::kCar:
          EXPECT_LT(o.height, camera_height);
          EXPECT_GT(o.length, 3.5);
          break;
        default:
          EXPECT_LT(o.length, 2.0);
      }
      // Not garish: no colour channel far from the others.
      EXPECT_LT(o.colour_bgr.maxCoeff() - o.colour_bgr.minCoeff(), 0.5f);
      switch (o.motion) {
        case Motion::kOncoming:
          EXPECT_LT(o.vs, 0);
          EXPECT_EQ(o.vd, 0);
          break;
        case Motion::kSameFaster:
          EXPECT_GT(o.vs, v_ego);
          break;
        case Motion::kSameSlower:
          EXPECT_GT(o.vs, 0);
          EXPECT_LT(o.vs, 7.0);
          break;
        case Motion::kCrossing:
          EXPECT_EQ(o.vs, 0);
          EXPECT_NE(o.vd, 0);
          break;
        case Motion::kParked:
          EXPECT_EQ(o.vs, 0);
          EXPECT_EQ(o.vd, 0);
          break;
        case Motion::kStory:
          ADD_FAILURE() << "random traffic has no story objects";
      }
    }
  }
  for (Kind k : {Kind::kCar, Kind::kVan, Kind::kBus, Kind::kCyclist, Kind::kPedestrian})
    EXPECT_GT(kinds[k], 0) << "kind " << static_cast<int>(k);
  for (Motion m : {Motion::kOncoming, Motion::kSameFaster, Motion::kSameSlower, Motion::kCrossing,
                   Motion::kParked})
    EXPECT_GT(motions[m], 0) << "motion " << static_cast<int>(m);
  EXPECT_GT(counts.size(), 1u) << "the count is random";
}

TEST(SynthTraffic, NoObjectEverOverlapsTheEgo) {
  int checked = 0;
  for (uint64_t seed = 1; seed <= 10; ++seed) {
    for (int count : {8, 24}) {
      const SynthScene scene(Traffic(seed, count));
      const double T = scene.options().DurationSeconds();
      for (double t = 0; t <= T; t += 0.01) {
        const Pose ego = scene.WorldFromVehicle(t);
        const Eigen::Vector2d ax = ego.linear().col(0).head<2>().normalized();
        const auto ego_corners = Corners(ego.translation().head<2>(), ax, SynthScene::kEgoFront,
                                         SynthScene::kEgoRear, SynthScene::kEgoHalfWidth);
        for (const ObjectBox& box : scene.ObjectsAt(t)) {
          const Eigen::Vector2d bx = box.world_from_object.linear().col(0).head<2>().normalized();
          const auto corners = Corners(box.world_from_object.translation().head<2>(), bx,
                                       box.half_size.x(), -box.half_size.x(), box.half_size.y());
          ASSERT_FALSE(Intersect(ego_corners, corners))
              << "seed " << seed << " count " << count << " t " << t << " kind "
              << static_cast<int>(box.object->kind) << " motion "
              << static_cast<int>(box.object->motion);
          ++checked;
        }
      }
    }
  }
  EXPECT_GT(checked, 100000);
}

// ---- free share ----

BevGrid Grid(double resolution) {
  BevGrid grid;  // 4 .. 29.6 m ahead, -6.4 .. 6.4 m
  grid.resolution = resolution;
  return grid;
}

std::vector<size_t> Frames(size_t first, size_t last) {
  std::vector<size_t> frames;
  for (size_t f = first; f <= last; ++f) frames.push_back(f);
  return frames;
}

TEST(SynthFreeShare, EverySeenCellIsFreeWithoutObjects) {
  const SynthGroundTruth gt = MakeSynthGroundTruth(SynthPreset("test"));
  ASSERT_TRUE(gt.scene->objects().empty());
  const BevGrid grid = Grid(0.1);
  cv::Mat share, views;
  RenderGroundTruthFreeShare(gt, 0, Frames(0, 40), gt.road_plane, grid, &share, &views);
  ASSERT_EQ(share.rows, grid.rows());
  ASSERT_EQ(share.cols, grid.cols());
  ASSERT_EQ(share.type(), CV_8UC1);
  ASSERT_EQ(views.type(), CV_8UC1);
  int seen = 0;
  for (int r = 0; r < share.rows; ++r)
    for (int c = 0; c < share.cols; ++c) {
      const int v = views.at<uint8_t>(r, c);
      EXPECT_LE(v, 41);
      EXPECT_EQ(share.at<uint8_t>(r, c), v > 0 ? 255 : 0);
      seen += v > 0;
    }
  // The label frame itself sees most of the grid.
  EXPECT_GT(seen, share.rows * share.cols / 2);
  // A cell straight ahead at 10 m is seen by the label frame and the next ones.
  EXPECT_GE(views.at<uint8_t>(grid.rows() - 60, grid.cols() / 2), 5);
}

// A static wall taller than the camera across the whole road: every road
// point beyond or under it is hidden from every camera before it, every point
// before it is free. Exact, and independent of the slab test.
TEST(SynthFreeShare, WallTallerThanTheCameraHidesExactlyWhatIsBehindIt) {
  auto scene = std::make_shared<SynthScene>(SynthPreset("test"));
  const double s_wall = scene->DriveS(0) + 18.0;
  SynthObject wall;
  wall.kind = SynthObject::Kind::kBus;
  wall.s0 = s_wall;
  wall.d0 = scene->DriveD(0);
  wall.length = 1.0;
  wall.width = 30.0;
  wall.height = 3.0;
  scene->SetObjects({wall});
  const SynthGroundTruth gt = MakeSynthGroundTruth(scene);
  std::vector<size_t> frames;
  for (size_t f = 0; f < gt.timestamps.size(); ++f) {
    if (scene->DriveS(scene->TimeOf(gt.timestamps[f])) + SynthScene::kEgoFront < s_wall - 1.0)
      frames.push_back(f);
  }
  ASSERT_GE(frames.size(), 10u);
  const BevGrid grid = Grid(0.1);
  cv::Mat share, views;
  RenderGroundTruthFreeShare(gt, 0, frames, gt.road_plane, grid, &share, &views);
  const ObjectBox box = scene->ObjectsAt(0).front();
  const Pose object_from_world = box.world_from_object.inverse();
  const Pose world_from_road = gt.world_from_vehicle[0] * gt.road_plane.VehicleFromRoad();
  int hidden = 0, open = 0;
  for (int r = 0; r < share.rows; ++r)
    for (int c = 0; c < share.cols; ++c) {
      if (views.at<uint8_t>(r, c) == 0) {
        EXPECT_EQ(share.at<uint8_t>(r, c), 0);
        continue;
      }
      const Eigen::Vector2d xy = grid.CellCenter(r, c);
      const double x_local =
          (object_from_world * (world_from_road * Eigen::Vector3d(xy.x(), xy.y(), 0))).x();
      const int expected = x_local < -0.5 ? 255 : 0;
      ASSERT_EQ(share.at<uint8_t>(r, c), expected) << r << " " << c << " x_local " << x_local;
      (expected ? open : hidden)++;
    }
  EXPECT_GT(hidden, 1000);
  EXPECT_GT(open, 1000);
}

// Segment a -> b against a box, as the intersection of the six half-spaces of
// its faces in the world frame (Cyrus-Beck), not the renderer's slabs.
bool SegmentHitsBox(const ObjectBox& box, const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
  const Eigen::Matrix3d R = box.world_from_object.linear();
  const Eigen::Vector3d o = box.world_from_object.translation();
  const Eigen::Vector3d h = box.half_size;
  double t0 = 0, t1 = 1;
  for (int axis = 0; axis < 3; ++axis) {
    for (int side : {-1, 1}) {
      // Face plane: n . p <= offset (outward normal n).
      const Eigen::Vector3d n = side * R.col(axis);
      const double extent = axis < 2 ? h[axis] : (side > 0 ? 0.0 : 2 * h.z());
      const double offset = n.dot(o) + extent;
      const double fa = n.dot(a) - offset, fb = n.dot(b) - offset;
      if (fa > 0 && fb > 0) return false;
      if (fa > 0) t0 = std::max(t0, fa / (fa - fb));
      if (fb > 0) t1 = std::min(t1, fa / (fa - fb));
      if (t0 > t1) return false;
    }
  }
  return t0 < 1.0;
}

TEST(SynthFreeShare, MovingTallVanMatchesAnIndependentComputation) {
  auto scene = std::make_shared<SynthScene>(SynthPreset("test"));
  // A van crossing 9 m ahead, a car parked ahead at the kerb, a pedestrian.
  SynthObject van;
  van.kind = SynthObject::Kind::kVan;
  van.length = 5.5;
  van.width = 2.0;
  van.height = 2.6;
  van.s0 = scene->DriveS(0) + 14.0;
  van.vd = 4.0;
  van.d0 = scene->DriveD(0) - 4.0;
  SynthObject car = van;
  car.kind = SynthObject::Kind::kCar;
  car.height = 1.45;
  car.length = 4.4;
  car.width = 1.8;
  car.vd = 0;
  car.s0 = scene->DriveS(0) + 22.0;
  car.d0 = scene->DriveD(0) + 2.2;
  SynthObject walker = car;
  walker.kind = SynthObject::Kind::kPedestrian;
  walker.length = walker.width = 0.5;
  walker.height = 1.75;
  walker.s0 = scene->DriveS(0) + 12.0;
  walker.d0 = scene->DriveD(0) - 2.5;
  walker.vs = 1.2;
  scene->SetObjects({van, car, walker});
  const SynthGroundTruth gt = MakeSynthGroundTruth(scene);
  const std::vector<size_t> frames = Frames(0, 20);
  const BevGrid grid = Grid(0.1);
  cv::Mat share, views;
  RenderGroundTruthFreeShare(gt, 0, frames, gt.road_plane, grid, &share, &views);

  // Independent: the same visibility rule, the occlusion by half-spaces.
  const CameraModel& camera = scene->camera();
  const auto& bonnet = scene->options().bonnet;
  const Pose world_from_road = gt.world_from_vehicle[0] * gt.road_plane.VehicleFromRoad();
  int mismatches = 0, partial = 0;
  for (int r = 0; r < share.rows; ++r)
    for (int c = 0; c < share.cols; ++c) {
      const Eigen::Vector2d xy = grid.CellCenter(r, c);
      const Eigen::Vector3d p = world_from_road * Eigen::Vector3d(xy.x(), xy.y(), 0);
      int seeing = 0, free = 0;
      for (size_t f : frames) {
        const Pose& world_from_vehicle = gt.world_from_vehicle[f];
        const Eigen::Vector3d q = world_from_vehicle.inverse() * p;
        const auto raw = camera.ProjectToRaw(q);
        if (q.x() <= 0 || !raw || raw->x() < -0.5 || raw->y() < -0.5 ||
            raw->x() >= camera.width() - 0.5 || raw->y() >= camera.height() - 0.5)
          continue;
        const Eigen::Vector3d on_bonnet = q * (bonnet.drop / q.z());
        if (std::abs(on_bonnet.y()) <= bonnet.half_width &&
            on_bonnet.x() <= bonnet.front - bonnet.curvature * on_bonnet.y() * on_bonnet.y())
          continue;
        ++seeing;
        bool hit = false;
        for (const ObjectBox& box : scene->ObjectsAt(scene->TimeOf(gt.timestamps[f])))
          hit |= SegmentHitsBox(box, world_from_vehicle.translation(), p);
        free += !hit;
      }
      const int expected = seeing ? static_cast<int>(std::lround(255.0 * free / seeing)) : 0;
      mismatches += share.at<uint8_t>(r, c) != expected || views.at<uint8_t>(r, c) != seeing;
      partial += expected > 0 && expected < 255;
    }
  EXPECT_EQ(mismatches, 0);
  EXPECT_GT(partial, 500) << "the moving van should hide cells in some views only";

  // Deterministic whatever the thread count.
  cv::Mat again;
  RenderGroundTruthFreeShare(gt, 0, frames, gt.road_plane, grid, &again);
  EXPECT_EQ(cv::countNonZero(again != share), 0);
}

}  // namespace
}  // namespace bipm
