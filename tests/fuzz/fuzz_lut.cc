// models/<name>_distortion_lut.bin. The first 4 bytes choose the image size
// the reader is asked for (so sizes that do and do not match both occur); the
// rest is the file.
#include <cstring>
#include <vector>

#include "camera/sdk_model.h"
#include "core/error.h"
#include "fuzz/fuzz_util.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (size < 4) return 0;
  uint16_t width = 0, height = 0;
  std::memcpy(&width, data, 2);
  std::memcpy(&height, data + 2, 2);
  const auto path = bipm::fuzz::WriteInput(data + 4, size - 4, "model_distortion_lut.bin");
  try {
    std::vector<double> lut_x, lut_y;
    bipm::ReadSdkLut(path, width, height, &lut_x, &lut_y);
    const size_t n = static_cast<size_t>(width) * height;
    if (lut_x.size() != n || lut_y.size() != n) __builtin_trap();
  } catch (const bipm::Error&) {
  }
  // Also the size check alone, with a file of the size matching the image.
  if ((size - 4) % 16 == 0 && size > 4) {
    const int pixels = static_cast<int>((size - 4) / 16);
    try {
      std::vector<double> lut_x, lut_y;
      bipm::ReadSdkLut(path, pixels, 1, &lut_x, &lut_y);
    } catch (const bipm::Error&) {
    }
  }
  return 0;
}
