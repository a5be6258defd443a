// The scripted traffic of the drive story (objects.traffic: story): cars
// ahead and oncoming, a cyclist over the zebra, a pedestrian on the crossing
// while the ego waits at the stop line, pedestrians and cars crossing on the
// approach, an overtaken cyclist; roles in a fixed order, sizes and speeds
// from a hash of the seed.
#pragma once

#include <cstdint>
#include <functional>
#include <vector>

#include "synth/scene.h"

namespace bipm {

// What the story needs of the drive and the road (road coordinates: s along
// the road, d to the right of its centre line).
struct StoryRoad {
  double duration = 0.0;  // seconds of the drive
  double v_max = 0.0;     // the ego's top speed, m/s
  double lane_width = 0.0;
  double s_stop = 0.0, t_stop = 0.0;  // where and when the ego stops
  double d_from = 0.0;                // the ego's lane before its lane change
  double oncoming_d = 0.0, inner_d = 0.0, kerbside_d = 0.0, cycle_d = 0.0;  // lane centres
  std::function<double(double)> drive_s;                                    // the ego's s at time t
};

std::vector<SynthObject> StoryObjects(const StoryRoad& road, uint64_t seed, int count);

}  // namespace bipm
