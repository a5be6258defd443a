#include "robotcar/timestamps.h"

#include <sstream>

#include "core/error.h"
#include "core/files.h"
#include "robotcar/text_lines.h"

namespace bipm {

std::vector<TimestampEntry> ReadTimestampsFile(const std::filesystem::path& path,
                                               std::vector<Problem>* problems) {
  TextLineReader reader(path);
  const std::string file = path.string();
  std::vector<TimestampEntry> entries;
  std::string line;
  bool too_long = false;
  while (reader.Next(&line, &too_long)) {
    const int64_t line_number = reader.line_number();
    if (too_long) {
      AddProblem(problems, file, line_number, "line too long; entry skipped");
      continue;
    }
    if (Trim(line).empty()) continue;
    std::istringstream in(line);
    std::vector<std::string> fields;
    std::string field;
    while (in >> field) fields.push_back(field);
    int64_t timestamp = 0, chunk = 0;
    if (fields.size() != 2 || !ParseInt64(fields[0], &timestamp) ||
        !ParseInt64(fields[1], &chunk)) {
      AddProblem(
          problems, file, line_number,
          "expected '<timestamp> <chunk>' (two integers), got '" + Trim(line) + "'; entry skipped");
      continue;
    }
    if (timestamp <= 0 || chunk < 0 || chunk > 1000000) {
      AddProblem(
          problems, file, line_number,
          Concat("implausible timestamp ", timestamp, " or chunk ", chunk, "; entry skipped"));
      continue;
    }
    if (!entries.empty() && timestamp == entries.back().timestamp) {
      AddProblem(problems, file, line_number,
                 Concat("duplicate timestamp ", timestamp, "; entry skipped"));
      continue;
    }
    if (!entries.empty() && timestamp < entries.back().timestamp) {
      AddProblem(problems, file, line_number,
                 Concat("timestamp ", timestamp, " is earlier than the previous entry ",
                        entries.back().timestamp, " (not monotonic); entry skipped"));
      continue;
    }
    entries.push_back({timestamp, static_cast<int>(chunk)});
  }
  if (entries.empty()) throw InputError(file, "no valid '<timestamp> <chunk>' entries");
  return entries;
}

}  // namespace bipm
