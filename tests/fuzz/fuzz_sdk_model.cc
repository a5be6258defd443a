// models/<name>.txt (SDK intrinsics).
#include <cmath>

#include "camera/sdk_model.h"
#include "core/error.h"
#include "fuzz/fuzz_util.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const auto path = bipm::fuzz::WriteInput(data, size, "stereo_narrow_left.txt");
  try {
    const bipm::SdkIntrinsics intrinsics = bipm::ReadSdkIntrinsics(path);
    if (!std::isfinite(intrinsics.fx) || !std::isfinite(intrinsics.fy) ||
        !std::isfinite(intrinsics.cx) || !std::isfinite(intrinsics.cy)) {
      __builtin_trap();
    }
  } catch (const bipm::Error&) {
  }
  return 0;
}
