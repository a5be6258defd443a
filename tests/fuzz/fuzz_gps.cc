// gps/gps.csv.
#include "core/error.h"
#include "fuzz/fuzz_util.h"
#include "robotcar/gps.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const auto path = bipm::fuzz::WriteInput(data, size, "gps.csv");
  try {
    const bipm::GpsData gps = bipm::ReadGps(path);
    if (gps.rows.empty()) __builtin_trap();
    if (gps.ned.size() != gps.rows.size()) __builtin_trap();
  } catch (const bipm::Error&) {
  }
  return 0;
}
