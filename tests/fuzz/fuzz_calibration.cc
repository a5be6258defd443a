// The calibration YAML (lib/bev/calibration.h), parsed from memory. Any text
// either loads or throws bipm::Error; a file that loads must validate,
// round-trip through CalibrationToYaml (an exception there escapes and is
// reported as a crash), and give an ego mask of the image size.
#include "bev/calibration.h"
#include "core/error.h"
#include "fuzz/fuzz_util.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string text = bipm::fuzz::AsString(data, size);
  const char* kBase = "/nonexistent_bipm_fuzz_dir";
  bipm::Calibration calib;
  try {
    calib = bipm::CalibrationFromYaml(text, "fuzz.yaml", kBase);
  } catch (const bipm::Error&) {
    return 0;
  }
  calib.Validate();
  const std::string again = bipm::CalibrationToYaml(calib);
  const bipm::Calibration reparsed = bipm::CalibrationFromYaml(again, "again.yaml", kBase);
  if (bipm::CalibrationToYaml(reparsed) != again) __builtin_trap();
  if (calib.ego_mask.png.empty()) {
    const cv::Mat mask = bipm::BuildEgoMask(calib);
    if (mask.cols != calib.image_width || mask.rows != calib.image_height) __builtin_trap();
  }
  return 0;
}
