// Random traffic from the seed (objects.traffic: random): kinds (cars, vans
// and buses taller than the camera, cyclists, pedestrians), directions
// (oncoming, same direction faster and slower, crossing, parked), counts,
// speeds and lateral positions all drawn from a hash of the seed. Every
// object keeps clear of the ego and of the objects placed before it at every
// instant of the drive; one that would not is drawn again (up to 32 times).
#pragma once

#include <cstdint>
#include <functional>
#include <vector>

#include "synth/scene.h"

namespace bipm {

// What the traffic needs of the drive and the road (road coordinates: s
// along the road, d to the right of its centre line).
struct TrafficRoad {
  double duration = 0.0;      // seconds of the drive
  double v_max = 0.0;         // the ego's top speed, m/s
  double drive_length = 0.0;  // metres of s the ego covers
  double lane_width = 0.0;
  double oncoming_d = 0.0, inner_d = 0.0, kerbside_d = 0.0, cycle_d = 0.0;  // lane centres
  std::function<double(double)> drive_s, drive_d;  // the ego's s and d at time t
};

// About `expected` objects (0.5x to 1.5x of it, from the seed).
std::vector<SynthObject> RandomTraffic(const TrafficRoad& road, uint64_t seed, int expected);

}  // namespace bipm
