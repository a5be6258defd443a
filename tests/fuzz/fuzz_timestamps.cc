// <camera>.timestamps: every input either parses or throws bipm::Error.
#include <vector>

#include "core/error.h"
#include "fuzz/fuzz_util.h"
#include "robotcar/timestamps.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const auto path = bipm::fuzz::WriteInput(data, size, "stereo.timestamps");
  try {
    std::vector<bipm::Problem> problems;
    const auto entries = bipm::ReadTimestampsFile(path, &problems);
    // The reader promises strictly increasing timestamps.
    for (size_t i = 1; i < entries.size(); ++i) {
      if (entries[i].timestamp <= entries[i - 1].timestamp) __builtin_trap();
    }
  } catch (const bipm::Error&) {
  }
  return 0;
}
