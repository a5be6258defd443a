// <camera>.timestamps files: one "<timestamp> <chunk>" line per frame.
#pragma once

#include <cstdint>
#include <filesystem>
#include <vector>

#include "robotcar/problems.h"

namespace bipm {

struct TimestampEntry {
  int64_t timestamp;  // UNIX microseconds
  int chunk;
};

// Malformed lines, duplicates and entries not later than the previous kept
// entry are reported to *problems (when not null) and dropped. A missing file
// or one without a single valid entry throws InputError.
std::vector<TimestampEntry> ReadTimestampsFile(const std::filesystem::path& path,
                                               std::vector<Problem>* problems);

}  // namespace bipm
