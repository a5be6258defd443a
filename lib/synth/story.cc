#include "synth/story.h"

#include <cmath>

#include "synth/synth_random.h"

namespace bipm {
namespace {

using Kind = SynthObject::Kind;

const Eigen::Vector3f kStoryCarColours[] = {{0.15f, 0.15f, 0.70f}, {0.65f, 0.30f, 0.12f},
                                            {0.62f, 0.62f, 0.60f}, {0.85f, 0.85f, 0.85f},
                                            {0.08f, 0.08f, 0.09f}, {0.20f, 0.35f, 0.15f}};
const Eigen::Vector3f kCyclistColour{0.10f, 0.75f, 0.85f};

// 0 car ahead, 1 oncoming, 2 cyclist crossing at the zebra, 3 pedestrian on
// the crossing while the ego waits, 4 pedestrian crossing on the approach,
// 5 oncoming, 6 car crossing at a junction, 7 oncoming; then 8.. cyclist in
// the cycle lane, crossing pedestrian, car ahead, crossing car, oncoming, in
// turn.
int Role(int i) {
  static const int kRoles[] = {0, 1, 2, 3, 4, 1, 6, 1};
  static const int kLaterRoles[] = {7, 4, 0, 6, 1};
  return i < 8 ? kRoles[i] : kLaterRoles[(i - 8) % 5];
}

void Person(SynthObject* o, const Eigen::Vector3f& colour) {
  o->kind = Kind::kPedestrian;
  o->length = 0.5;
  o->width = 0.5;
  o->height = 1.75;
  o->colour_bgr = colour;
}

void Cyclist(SynthObject* o) {
  o->kind = Kind::kCyclist;
  o->length = 1.8;
  o->width = 0.6;
  o->height = 1.7;
  o->colour_bgr = kCyclistColour;
}

// Places the objects of the story one role at a time; the counters spread
// the objects of one role along the drive.
class Story {
 public:
  Story(const StoryRoad& road, uint64_t seed) : road_(road), seed_(seed) {}

  SynthObject Object(int i) {
    auto u = [&](int k) { return HashUniform(seed_, 500 + i, k); };
    SynthObject o;
    switch (Role(i)) {
      case 3:
        WaitingPedestrian(&o);
        break;
      case 1:
        Oncoming(u, &o);
        break;
      case 7:
        OvertakenCyclist(u, &o);
        break;
      case 2:
        ZebraCyclist(u, &o);
        break;
      case 4:
      case 6:
        Crossing(Role(i) == 4, u, &o);
        break;
      default:
        Ahead(u, &o);
    }
    if (o.kind == Kind::kCar) {
      o.length = 4.3 + 0.4 * u(3);
      o.width = 1.8;
      o.height = 1.45;
      o.colour_bgr = kStoryCarColours[static_cast<int>(u(4) * 6) % 6];
    } else if (o.kind == Kind::kVan) {
      o.length = 5.5;
      o.width = 2.0;
      o.height = 2.4;
      o.colour_bgr = {0.88f, 0.88f, 0.86f};
    }
    return o;
  }

 private:
  // First time the ego's camera reaches arc length s (the drive never reverses).
  double TimeAt(double s) const {
    double lo = 0, hi = road_.duration + 60.0;
    if (road_.drive_s(lo) >= s) return lo;
    for (int it = 0; it < 60; ++it) {
      const double mid = 0.5 * (lo + hi);
      (road_.drive_s(mid) >= s ? hi : lo) = mid;
    }
    return hi;
  }
  // Crossing traffic crosses the ego's lane `lead` metres ahead of the ego,
  // so it covers a road cell for a fraction of a second of the views that
  // cell gets (minority of the future views of every label), unlike traffic
  // ahead.
  void Cross(SynthObject* o, double s, double t_cross, double vd) const {
    o->s0 = s;
    o->vs = 0;
    o->vd = vd;
    o->d0 = road_.d_from - vd * t_cross;
  }
  // A pedestrian on the crossing while the ego waits at the stop line.
  void WaitingPedestrian(SynthObject* o) const {
    Person(o, {0.25f, 0.18f, 0.15f});
    o->s0 = road_.s_stop + 7.0 + 3.5;
    o->vd = -1.3;
    o->d0 = road_.lane_width + 2.0 - o->vd * road_.t_stop;
  }
  template <typename U>
  void Oncoming(U u, SynthObject* o) {
    o->kind = u(0) < 0.3 ? Kind::kVan : Kind::kCar;
    o->d0 = road_.oncoming_d;
    o->vs = -(9.0 + 4.0 * u(1));
    // Meets the ego while it moves (never at the stop, where a standing
    // view would be the only near one of the cells the car passes).
    static const double kMeet[] = {0.18, 0.62, 0.85, 0.28, 0.75};
    const double t_meet = (kMeet[oncoming_++ % 5] + 0.04 * u(2)) * road_.duration;
    o->s0 = road_.drive_s(t_meet) - o->vs * t_meet;
  }
  // In the cycle lane, slower than the ego: overtaken.
  template <typename U>
  void OvertakenCyclist(U u, SynthObject* o) {
    Cyclist(o);
    o->d0 = road_.cycle_d;
    o->vs = 4.0 + u(1);
    o->s0 = 12.0 + 30.0 * cyclists_++ + 5.0 * u(2);
  }
  // Across the zebra from the kerb, while the ego is 14 m before it.
  template <typename U>
  void ZebraCyclist(U u, SynthObject* o) const {
    Cyclist(o);
    const double line = road_.s_stop + 7.0;  // the stop line (SynthWorld::AddMarkings)
    const double s = line + 3.5 + 0.5 * u(2);
    Cross(o, s, TimeAt(s - 14.0), 4.5 + u(1));
  }
  // Crossing the road between the start and the stop: pedestrians from
  // alternate sides, cars at a junction (faster, so they clear a cell quickly).
  template <typename U>
  void Crossing(bool pedestrian, U u, SynthObject* o) {
    const int k = crossings_++;
    const double fraction = std::fmod(0.45 + 0.3 * k, 0.9) + 0.05;  // of the approach
    const double lead = pedestrian ? 16.0 : 12.0;
    const double s = road_.drive_s(fraction * road_.t_stop) + lead + u(2);
    const double side = k % 2 == 0 ? -1.0 : 1.0;  // -1: from the right
    if (pedestrian) {
      Person(o, {0.20f, 0.22f, 0.45f});
      Cross(o, s, TimeAt(s - lead), side * (1.4 + 0.3 * u(1)));
    } else {
      o->kind = Kind::kCar;
      Cross(o, s, TimeAt(s - lead), -side * (10.0 + 2.0 * u(1)));
    }
  }
  // Same direction, ahead and faster than the ego: never caught up.
  template <typename U>
  void Ahead(U u, SynthObject* o) {
    const bool inner = same_ % 2 == 0;
    o->kind = u(0) < 0.25 ? Kind::kVan : Kind::kCar;
    o->d0 = inner ? road_.inner_d : road_.kerbside_d;
    o->vs = road_.v_max + (inner ? 3.0 : 1.5);
    o->s0 = 16.0 + 25.0 * (same_ / 2) + 6.0 * u(2) + (inner ? 4.0 : 0.0);
    ++same_;
  }

  const StoryRoad& road_;
  const uint64_t seed_;
  int same_ = 0, oncoming_ = 0, cyclists_ = 0, crossings_ = 0;
};

}  // namespace

std::vector<SynthObject> StoryObjects(const StoryRoad& road, uint64_t seed, int count) {
  Story story(road, seed);
  std::vector<SynthObject> objects;
  for (int i = 0; i < count; ++i) objects.push_back(story.Object(i));
  return objects;
}

}  // namespace bipm
