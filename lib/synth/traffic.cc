#include "synth/traffic.h"

#include <algorithm>
#include <cmath>

#include "synth/synth_random.h"

namespace bipm {
namespace {

using Kind = SynthObject::Kind;
using Motion = SynthObject::Motion;

constexpr uint64_t kStream = 0x7472616666696300ULL;  // "traffic"

// Muted colours (BGR): paint of cars, vans and buses; clothes of people.
const Eigen::Vector3f kCarColours[] = {
    {0.15f, 0.15f, 0.55f}, {0.45f, 0.25f, 0.12f}, {0.62f, 0.62f, 0.60f}, {0.82f, 0.82f, 0.80f},
    {0.09f, 0.09f, 0.10f}, {0.20f, 0.32f, 0.16f}, {0.50f, 0.60f, 0.68f}, {0.40f, 0.36f, 0.33f}};
const Eigen::Vector3f kVanColours[] = {
    {0.86f, 0.86f, 0.84f}, {0.70f, 0.70f, 0.68f}, {0.45f, 0.32f, 0.22f}, {0.22f, 0.40f, 0.55f}};
const Eigen::Vector3f kBusColours[] = {
    {0.14f, 0.14f, 0.58f}, {0.52f, 0.38f, 0.18f}, {0.75f, 0.75f, 0.72f}};
const Eigen::Vector3f kClothes[] = {{0.25f, 0.18f, 0.15f}, {0.20f, 0.22f, 0.45f},
                                    {0.35f, 0.45f, 0.30f}, {0.15f, 0.45f, 0.55f},
                                    {0.55f, 0.50f, 0.45f}, {0.12f, 0.12f, 0.14f}};

// The draws of one attempt at one object: Uniform(k) in [0, 1), the k-th
// quantity of the attempt (the same k means the same quantity in every kind).
struct Draws {
  uint64_t seed, stream;
  int attempt;
  double Uniform(int k) const { return HashUniform(seed, stream, 64 * attempt + k); }
  double Pick(int k, double lo, double hi) const { return lo + (hi - lo) * Uniform(k); }
};

// Kerbs of the carriageway, the pavements beyond them (SynthWorld::Material).
double LeftKerb(const TrafficRoad& road) { return -2 * road.lane_width - 1.5; }
double RightKerb(const TrafficRoad& road) { return road.lane_width + 0.3; }

Kind DrawKind(const Draws& draw) {
  const double k = draw.Uniform(0);
  return k < 0.38   ? Kind::kCar
         : k < 0.53 ? Kind::kVan
         : k < 0.63 ? Kind::kBus
         : k < 0.80 ? Kind::kCyclist
                    : Kind::kPedestrian;
}

// Size and colour of o's kind.
void DrawShape(const Draws& draw, SynthObject* o) {
  switch (o->kind) {
    case Kind::kCar:
      o->length = draw.Pick(2, 3.9, 4.8);
      o->width = draw.Pick(3, 1.70, 1.85);
      o->height = draw.Pick(4, 1.40, 1.55);
      o->colour_bgr = kCarColours[static_cast<int>(draw.Uniform(5) * 8) % 8];
      break;
    case Kind::kVan:  // taller than the camera
      o->length = draw.Pick(2, 5.0, 6.2);
      o->width = draw.Pick(3, 1.95, 2.10);
      o->height = draw.Pick(4, 2.35, 2.75);
      o->colour_bgr = kVanColours[static_cast<int>(draw.Uniform(5) * 4) % 4];
      break;
    case Kind::kBus:  // single-decker, taller than vans
      o->length = draw.Pick(2, 10.0, 12.0);
      o->width = 2.50;
      o->height = draw.Pick(4, 3.0, 3.3);
      o->colour_bgr = kBusColours[static_cast<int>(draw.Uniform(5) * 3) % 3];
      break;
    case Kind::kCyclist:
      o->length = 1.8;
      o->width = 0.6;
      o->height = draw.Pick(4, 1.65, 1.85);
      o->colour_bgr = kClothes[static_cast<int>(draw.Uniform(5) * 6) % 6];
      break;
    case Kind::kPedestrian:
      o->length = draw.Pick(2, 0.45, 0.6);
      o->width = draw.Pick(3, 0.45, 0.6);
      o->height = draw.Pick(4, 1.55, 1.90);
      o->colour_bgr = kClothes[static_cast<int>(draw.Uniform(5) * 6) % 6];
      break;
  }
}

Motion DrawMotion(const Draws& draw, Kind kind) {
  const double m = draw.Uniform(1);
  if (kind == Kind::kCar || kind == Kind::kVan || kind == Kind::kBus) {
    return m < 0.30   ? Motion::kOncoming
           : m < 0.50 ? Motion::kSameFaster
           : m < 0.65 ? Motion::kSameSlower
           : m < 0.80 ? Motion::kCrossing
                      : Motion::kParked;
  }
  if (kind == Kind::kCyclist) {
    return m < 0.45 ? Motion::kSameSlower : m < 0.70 ? Motion::kOncoming : Motion::kCrossing;
  }
  return m < 0.60 ? Motion::kCrossing : m < 0.80 ? Motion::kOncoming : Motion::kSameSlower;
}

// Pedestrians walk along the pavement of either side.
double PavementD(const TrafficRoad& road, const Draws& draw) {
  const double left = LeftKerb(road), right = RightKerb(road);
  return draw.Uniform(8) < 0.5 ? draw.Pick(9, left - 2.9, left - 0.6)
                               : draw.Pick(9, right + 0.6, right + 2.9);
}

void PlaceOncoming(const TrafficRoad& road, const Draws& draw, SynthObject* o) {
  if (o->kind == Kind::kPedestrian) {
    o->d0 = PavementD(road, draw);
    o->vs = -draw.Pick(6, 1.1, 1.7);
    o->s0 = road.drive_s(0.0) + draw.Pick(7, 0.0, road.drive_length + 40.0);
    return;
  }
  // Meets the ego at a random time of the drive.
  const double t_meet = draw.Pick(7, 0.03, 0.97) * road.duration;
  if (o->kind == Kind::kCyclist) {
    o->d0 = RightKerb(road) - 0.8 + draw.Pick(9, -0.2, 0.2);
    o->vs = -draw.Pick(6, 3.5, 6.0);
  } else {
    o->d0 = road.oncoming_d + draw.Pick(9, -0.25, 0.25);
    o->vs = -(o->kind == Kind::kBus ? draw.Pick(6, 6.0, 10.0) : draw.Pick(6, 7.0, 13.0));
  }
  o->s0 = road.drive_s(t_meet) - o->vs * t_meet;
}

// In either lane of the drive, ahead; in the inner lane also from behind (it
// overtakes the ego while that is in the kerbside lane).
void PlaceSameFaster(const TrafficRoad& road, const Draws& draw, SynthObject* o) {
  const bool inner = draw.Uniform(8) < 0.5;
  o->d0 = (inner ? road.inner_d : road.kerbside_d) + draw.Pick(9, -0.2, 0.2);
  o->vs = road.v_max + draw.Pick(6, 1.5, 4.5);
  const bool behind = inner && draw.Uniform(10) < 0.4;
  o->s0 = road.drive_s(0.0) + (behind ? -draw.Pick(7, 10.0, 40.0) : draw.Pick(7, 8.0, 70.0));
}

void PlaceSameSlower(const TrafficRoad& road, const Draws& draw, SynthObject* o) {
  if (o->kind == Kind::kPedestrian) {
    o->d0 = PavementD(road, draw);
    o->vs = draw.Pick(6, 1.1, 1.7);
  } else if (o->kind == Kind::kCyclist) {
    o->d0 = road.cycle_d + draw.Pick(9, -0.2, 0.2);
    o->vs = draw.Pick(6, 3.5, 6.0);
  } else {
    // The other lane of the drive (the ego overtakes it), or far enough
    // ahead in its own lane that the ego only reaches it after changing
    // lanes: whatever the clearance check keeps.
    const bool inner = draw.Uniform(8) < 0.7;
    o->d0 = (inner ? road.inner_d : road.kerbside_d) + draw.Pick(9, -0.2, 0.2);
    o->vs = o->kind == Kind::kBus ? draw.Pick(6, 2.5, 5.0) : draw.Pick(6, 3.0, 6.5);
  }
  o->s0 = road.drive_s(0.0) + draw.Pick(7, 6.0, std::max(12.0, 0.9 * road.drive_length));
}

// Crosses the ego's lane `lead` metres ahead of the ego at t_cross.
void PlaceCrossing(const TrafficRoad& road, const Draws& draw, SynthObject* o) {
  const double lead = draw.Pick(7, 8.0, 32.0);
  const double t_cross = draw.Pick(10, 0.03, 0.97) * road.duration;
  double speed;
  switch (o->kind) {
    case Kind::kPedestrian:
      speed = draw.Pick(6, 1.1, 1.7);
      break;
    case Kind::kCyclist:
      speed = draw.Pick(6, 3.5, 5.5);
      break;
    case Kind::kBus:
      speed = draw.Pick(6, 4.0, 7.0);
      break;
    default:
      speed = draw.Pick(6, 6.0, 11.0);
  }
  o->vd = draw.Uniform(8) < 0.5 ? speed : -speed;
  o->vs = 0;
  o->s0 = road.drive_s(t_cross) + lead;
  o->d0 = road.drive_d(t_cross) - o->vd * t_cross;
}

void PlaceParked(const TrafficRoad& road, const Draws& draw, SynthObject* o) {
  const bool left = draw.Uniform(8) < 0.5;
  o->d0 = left ? LeftKerb(road) + 0.5 * o->width + 0.1 : RightKerb(road) - 0.5 * o->width - 0.1;
  o->s0 = road.drive_s(0.0) + draw.Pick(7, -5.0, road.drive_length + 20.0);
}

// One attempt at an object: kind, shape, motion and where it starts.
SynthObject DrawObject(const TrafficRoad& road, const Draws& draw) {
  SynthObject o;
  o.kind = DrawKind(draw);
  DrawShape(draw, &o);
  o.motion = DrawMotion(draw, o.kind);
  switch (o.motion) {
    case Motion::kOncoming:
      PlaceOncoming(road, draw, &o);
      break;
    case Motion::kSameFaster:
      PlaceSameFaster(road, draw, &o);
      break;
    case Motion::kSameSlower:
      PlaceSameSlower(road, draw, &o);
      break;
    case Motion::kCrossing:
      PlaceCrossing(road, draw, &o);
      break;
    case Motion::kParked:
      PlaceParked(road, draw, &o);
      break;
    case Motion::kStory:
      break;
  }
  return o;
}

// Whether an object keeps clear of the ego and of the objects placed so far
// at every instant, on conservative (s, d) rectangles (a box is aligned with
// its velocity: along s, or across for crossing traffic).
class Clearance {
 public:
  explicit Clearance(const TrafficRoad& road)
      : duration_(road.duration), steps_(static_cast<int>(std::ceil(road.duration / kDt))) {
    ego_.resize(steps_ + 1);
    for (int k = 0; k <= steps_; ++k) {
      const double t = Time(k), s = road.drive_s(t), d = road.drive_d(t);
      // 0.6 m of margin covers the ego's yaw during the lane change and the
      // road's curvature (the footprint is measured along s at the ego's d).
      ego_[k] = Rect{s + SynthScene::kEgoRear - 0.6, s + SynthScene::kEgoFront + 0.6,
                     d - SynthScene::kEgoHalfWidth - 0.6, d + SynthScene::kEgoHalfWidth + 0.6};
    }
  }
  bool Clear(const SynthObject& o) const {
    const Extent e = ExtentOf(o);
    for (int k = 0; k <= steps_; ++k) {
      const double t = Time(k);
      if (Overlaps(RectAt(e, t, 0.0), ego_[k])) return false;
      const Rect with_margin = RectAt(e, t, 0.3);
      for (const Extent& other : placed_) {
        if (Overlaps(with_margin, RectAt(other, t, 0.0))) return false;
      }
    }
    return true;
  }
  void Add(const SynthObject& o) { placed_.push_back(ExtentOf(o)); }

 private:
  // Time steps of the checks: at most 2 cm of relative motion at 40 m/s.
  static constexpr double kDt = 0.005;
  struct Rect {
    double s0, s1, d0, d1;
  };
  struct Extent {
    SynthObject object;
    double hs, hd;  // half extents along s and d
  };
  double Time(int k) const { return std::min(duration_, k * kDt); }
  static Extent ExtentOf(const SynthObject& o) {
    const double a = std::atan2(o.vd, o.vs), c = std::abs(std::cos(a)), sn = std::abs(std::sin(a));
    return Extent{o, 0.5 * (c * o.length + sn * o.width), 0.5 * (sn * o.length + c * o.width)};
  }
  static Rect RectAt(const Extent& e, double t, double margin) {
    const SynthObject& o = e.object;
    const double s = o.s0 + o.vs * t, d = o.d0 + o.vd * t;
    return Rect{s - e.hs - margin, s + e.hs + margin, d - e.hd - margin, d + e.hd + margin};
  }
  static bool Overlaps(const Rect& a, const Rect& b) {
    return a.s0 < b.s1 && b.s0 < a.s1 && a.d0 < b.d1 && b.d0 < a.d1;
  }

  double duration_;
  int steps_;
  std::vector<Rect> ego_;
  std::vector<Extent> placed_;
};

}  // namespace

std::vector<SynthObject> RandomTraffic(const TrafficRoad& road, uint64_t seed, int expected) {
  const int n =
      expected == 0
          ? 0
          : static_cast<int>(std::floor(expected * (0.5 + HashUniform(seed, kStream, 0)) + 0.5));
  std::vector<SynthObject> objects;
  objects.reserve(n);
  Clearance clearance(road);
  for (int i = 0; i < n; ++i) {
    const uint64_t stream = kStream + 1 + static_cast<uint64_t>(i);
    for (int attempt = 0; attempt < 32; ++attempt) {
      const SynthObject o = DrawObject(road, Draws{seed, stream, attempt});
      if (clearance.Clear(o)) {
        objects.push_back(o);
        clearance.Add(o);
        break;
      }
    }
  }
  return objects;
}

}  // namespace bipm
