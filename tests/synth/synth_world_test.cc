// Options, road geometry and world shading of the synthetic traversal.
#include <gtest/gtest.h>

#include <cctype>
#include <cmath>
#include <set>
#include <sstream>

#include "core/error.h"
#include "synth/road.h"
#include "synth/scene.h"
#include "synth/synth_options.h"
#include "synth/world.h"

namespace bipm {
namespace {

TEST(SynthOptions, PresetsValidateAndRoundTripThroughYaml) {
  for (const char* name : {"test", "demo", "night", "dynamic"}) {
    SynthOptions o = SynthPreset(name);
    EXPECT_NO_THROW(o.Validate()) << name;
    o.seed = 12345;
    o.camera.k2 = 0.0123456789012345;
    const SynthOptions back = SynthOptionsFromYaml(SynthOptionsToYaml(o), "mem.yaml");
    EXPECT_EQ(SynthOptionsToYaml(back), SynthOptionsToYaml(o)) << name;
    EXPECT_EQ(back.seed, 12345u);
    EXPECT_EQ(back.camera.k2, o.camera.k2);
  }
  EXPECT_EQ(SynthPreset("test").camera.width, 320);
  EXPECT_EQ(SynthPreset("demo").camera.width, 1280);
  EXPECT_TRUE(SynthPreset("night").lighting.night);
  EXPECT_GT(SynthPreset("dynamic").objects.count, 0);
  EXPECT_THROW(SynthPreset("nope"), Error);
}

TEST(SynthOptions, RejectsBadValuesAndUnknownKeys) {
  SynthOptions o = SynthPreset("test");
  o.camera.width = 321;  // odd: no whole Bayer quads
  EXPECT_THROW(o.Validate(), Error);
  o = SynthPreset("test");
  o.camera.k1 = -0.45;  // folds back inside the image
  EXPECT_THROW(o.Validate(), Error);
  o = SynthPreset("test");
  o.drive.stop_fraction = 0.9;
  EXPECT_THROW(o.Validate(), Error);
  EXPECT_THROW(SynthOptionsFromYaml("camera:\n  widht: 3\n", "x.yaml"), InputError);
  EXPECT_THROW(SynthOptionsFromYaml("camera:\n  width: abc\n", "x.yaml"), InputError);
  EXPECT_THROW(SynthOptionsFromYaml("[1, 2", "x.yaml"), InputError);
  try {
    SynthOptionsFromYaml("preset: test\ncamera:\n  width: 100000\n", "bad.yaml");
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("bad.yaml"), std::string::npos);
  }
}

// Every numeric option of synth.yaml, walked through the file itself: a value
// far out of any range is refused with a message naming that option, except
// the few options that take any value.
TEST(SynthOptions, EveryNumericFieldIsRangeCheckedByName) {
  const std::string yaml = SynthOptionsToYaml(SynthPreset("test"));
  const std::set<std::string> unbounded = {"seed", "drive.start_timestamp"};
  std::istringstream lines(yaml);
  std::string line, group;
  int checked = 0;
  size_t offset = 0;
  while (std::getline(lines, line)) {
    const size_t start = offset;
    offset += line.size() + 1;
    if (line.empty() || line[0] == '#') continue;
    if (line.back() == ':') {
      group = line.substr(0, line.size() - 1);
      continue;
    }
    const size_t colon = line.find(": ");
    const std::string key = line.substr(0, colon);
    const std::string value = line.substr(colon + 2);
    if (value.empty() || !(std::isdigit(value[0]) || value[0] == '-')) continue;  // text, lists
    const bool nested = key.rfind("  ", 0) == 0;
    const std::string name = nested ? group + "." + key.substr(2) : key;
    if (unbounded.count(name)) continue;
    std::string edited = yaml;
    edited.replace(start, line.size(), key + ": 1e12");
    try {
      SynthOptionsFromYaml(edited, "walk.yaml");
      ADD_FAILURE() << name << " = 1e12 was accepted";
    } catch (const InputError& e) {
      EXPECT_NE(std::string(e.what()).find(name), std::string::npos) << e.what();
    }
    ++checked;
  }
  EXPECT_GT(checked, 60);  // the walk reached the options (75 numbers in the file)
}

TEST(SynthOptions, IntrinsicsScaleWithTheImage) {
  SynthOptions o = SynthPreset("demo");
  auto k = o.Intrinsics();
  EXPECT_NEAR(k[0], 964.828979, 1e-9);
  EXPECT_NEAR(k[2], 643.788025, 1e-9);
  o.camera.width = 640;
  o.camera.height = 480;
  k = o.Intrinsics();
  EXPECT_NEAR(k[0], 964.828979 / 2, 1e-9);
  EXPECT_NEAR(k[2], (643.788025 + 0.5) / 2 - 0.5, 1e-9);
}

TEST(RoadCentreline, CurvilinearRoundTripOnStraightsAndArcs) {
  RoadCentreline road(-20.0, 10.0, -5.0, 0.4,
                      {{40.0, 0.0}, {50.0, -1.0 / 60}, {30.0, 0.0}, {40.0, 1.0 / 45}, {80.0, 0.0}});
  for (double s = -15; s < 220; s += 3.7) {
    for (double d : {-9.0, -3.2, 0.0, 1.5, 6.0}) {
      const Eigen::Vector2d p = road.Point(s, d);
      const Eigen::Vector2d sd = road.ToCurvilinear(p.x(), p.y());
      EXPECT_NEAR(sd.x(), s, 1e-7) << s << " " << d;
      EXPECT_NEAR(sd.y(), d, 1e-7) << s << " " << d;
    }
  }
  // Heading is continuous and the arcs turn by length * curvature.
  EXPECT_NEAR(road.Heading(-20), 0.4, 1e-12);
  EXPECT_NEAR(road.Heading(69.999), 0.4 - 50.0 / 60, 1e-4);
  // Points are continuous at segment joints.
  EXPECT_LT((road.Point(19.999999, 0) - road.Point(20.000001, 0)).norm(), 1e-5);
  // Moving along d is moving along the right normal.
  const double h = road.Heading(5.0);
  const Eigen::Vector2d step = road.Point(5.0, 1.0) - road.Point(5.0, 0.0);
  EXPECT_NEAR(step.x(), -std::sin(h), 1e-9);
  EXPECT_NEAR(step.y(), std::cos(h), 1e-9);
}

TEST(RoadCentreline, SlopeProfileIsSmoothAndConsistent) {
  RoadCentreline road(-10.0, 0, 0, 0, {{500.0, 0.0}});
  road.SetSlope(100.0, 160.0, 0.06);
  EXPECT_EQ(road.Elevation(50.0), 0.0);
  // Total rise = grade * (length - ramp), ramp = min(15, 60 / 3).
  EXPECT_NEAR(road.Elevation(300.0), -0.06 * (60.0 - 15.0), 1e-9);
  for (double s = 95; s < 170; s += 0.5) {
    const double numeric = -(road.Elevation(s + 1e-4) - road.Elevation(s - 1e-4)) / 2e-4;
    EXPECT_NEAR(numeric, road.Grade(s), 1e-6) << s;
  }
}

TEST(NoiseTile, MipLevelsAverageAndWrap) {
  NoiseTile tile(7, 6);  // 64x64
  EXPECT_NEAR(tile.Sample(3.5, 5.5, 0), tile.Sample(3.5 + 64, 5.5 - 128, 0), 1e-5);
  // The coarsest level is the tile mean; fine samples vary.
  double mean = 0, var = 0;
  for (int y = 0; y < 64; ++y) {
    for (int x = 0; x < 64; ++x) {
      const float v = tile.Sample(x + 0.5f, y + 0.5f, 0);
      mean += v;
      var += v * v;
    }
  }
  mean /= 4096;
  var = var / 4096 - mean * mean;
  EXPECT_NEAR(tile.Sample(10, 10, 20), mean, 1e-4);
  EXPECT_GT(var, 0.05);
}

TEST(SynthWorld, MarkingsAreWhereTheyArePlaced) {
  const SynthOptions o = SynthPreset("test");
  SynthWorld world(o, RoadLayout{30.0, 10.0});
  const RoadCentreline& road = world.road();
  // The stop line sits 7 m beyond the stop position, across the drive's lanes.
  const Eigen::Vector2d on = road.Point(10.0 + 7.15, -2.0);
  EXPECT_TRUE(world.Shade(on.x(), on.y(), 0.01f).paint);
  const Eigen::Vector2d before = road.Point(10.0 + 6.7, -2.0);
  EXPECT_FALSE(world.Shade(before.x(), before.y(), 0.01f).paint);
  // The solid edge line of the oncoming side runs everywhere.
  const double edge = o.road.lane_width + 0.3 - 0.2;
  for (double s = -50; s < 100; s += 11.3) {
    const Eigen::Vector2d p = road.Point(s, edge);
    EXPECT_TRUE(world.Shade(p.x(), p.y(), 0.01f).paint) << s;
  }
  // A custom marking set replaces everything.
  RoadMarking square;
  square.s_min = 5;
  square.s_max = 6;
  square.d_min = -1;
  square.d_max = 0;
  square.colour_bgr = {0.1f, 0.2f, 0.3f};
  world.SetMarkings({square});
  const Eigen::Vector2d in = road.Point(5.5, -0.5), out = road.Point(10.0 + 7.15, -2.0);
  const GroundSample g = world.Shade(in.x(), in.y(), 0.01f);
  EXPECT_TRUE(g.paint);
  EXPECT_NEAR(g.albedo_bgr[2], 0.3f * (1 + 0.0f), 0.06f);
  EXPECT_FALSE(world.Shade(out.x(), out.y(), 0.01f).paint);
}

TEST(SynthScene, DriveHasStopLaneChangeAndChainedPoses) {
  SynthOptions o = SynthPreset("demo");
  o.drive.frames = 200;  // the story scales with the duration
  const SynthScene scene(o);
  const double T = o.DurationSeconds();
  // Standing still in the stop phase.
  const double t_stop =
      (o.drive.brake_start_fraction + o.drive.brake_fraction + 0.5 * o.drive.stop_fraction) * T;
  EXPECT_LT((scene.WorldFromVehicle(t_stop).translation() -
             scene.WorldFromVehicle(t_stop + 0.2).translation())
                .norm(),
            1e-9);
  // Speeds before and after.
  EXPECT_NEAR(scene.DriveS(0.1) - scene.DriveS(0.0), o.drive.speed_start * 0.1, 1e-9);
  EXPECT_NEAR(scene.DriveS(T) - scene.DriveS(T - 0.1), o.drive.speed_end * 0.1, 1e-9);
  // The lane change moves one lane to the right (towards the centre line).
  EXPECT_NEAR(scene.DriveD(T) - scene.DriveD(0), o.road.lane_width, 1e-9);
  // The camera stays at the true height above the road, and sees it at the true pitch.
  for (size_t i = 0; i < scene.frame_count(); i += 17) {
    const Pose w = scene.FrameWorldFromVehicle(i);
    EXPECT_NEAR(w.translation().z(), -o.mount.height, 1e-9);
    const Pose road_from_vehicle = scene.road_plane().RoadFromVehicle();
    EXPECT_LT((road_from_vehicle.translation() - Eigen::Vector3d(0, 0, -o.mount.height)).norm(),
              1e-12);
  }
}

}  // namespace
}  // namespace bipm
