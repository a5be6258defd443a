// extrinsics/<sensor>.txt, read under a camera name and a non-camera name
// (the two directions of the SDK).
#include <cmath>

#include "core/error.h"
#include "fuzz/fuzz_util.h"
#include "robotcar/extrinsics.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  for (const char* name : {"stereo.txt", "ins.txt"}) {
    const auto path = bipm::fuzz::WriteInput(data, size, name);
    try {
      const auto xyzrpy = bipm::ReadExtrinsicsXyzRpy(path);
      for (double v : xyzrpy) {
        if (!std::isfinite(v)) __builtin_trap();
      }
      const bipm::Pose pose = bipm::ReadExtrinsics(path);
      if (!pose.matrix().allFinite()) __builtin_trap();
    } catch (const bipm::Error&) {
    }
  }
  return 0;
}
