// vo/vo.csv: parse, then query the chained trajectory.
#include <cmath>

#include "core/error.h"
#include "fuzz/fuzz_util.h"
#include "robotcar/vo.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const auto path = bipm::fuzz::WriteInput(data, size, "vo.csv");
  try {
    const bipm::VoData vo = bipm::ReadVo(path);
    for (size_t i = 0; i < vo.rows.size(); ++i) {
      const auto& row = vo.rows[i];
      for (double v : row.xyzrpy) {
        if (!std::isfinite(v)) __builtin_trap();  // NaN/inf rows must be skipped
      }
      if (row.source_timestamp <= row.destination_timestamp) __builtin_trap();
      if (i > 0) (void)vo.Continuous(vo.rows[i - 1].source_timestamp, row.source_timestamp);
    }
    for (size_t b : vo.break_rows) {
      if (b >= vo.rows.size()) __builtin_trap();
    }
  } catch (const bipm::Error&) {
  }
  return 0;
}
