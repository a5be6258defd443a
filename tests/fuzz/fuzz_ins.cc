// gps/ins.csv with the identity lever arm.
#include "core/error.h"
#include "fuzz/fuzz_util.h"
#include "robotcar/ins.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const auto path = bipm::fuzz::WriteInput(data, size, "ins.csv");
  try {
    const bipm::InsData ins = bipm::ReadIns(path, bipm::Pose::Identity());
    if (ins.rows.empty()) __builtin_trap();  // no valid row must throw
    for (size_t i = 1; i < ins.rows.size(); ++i) {
      if (ins.rows[i].timestamp <= ins.rows[i - 1].timestamp) __builtin_trap();
    }
  } catch (const bipm::Error&) {
  }
  return 0;
}
