// Per-row and per-frame faults that a reader reports and skips. Structural
// faults (missing file, unknown layout) throw instead.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

namespace bipm {

struct Problem {
  std::string file;
  int64_t line = 0;  // 1-based; 0 = the whole file, or a frame named in `message`
  std::string message;
  // "file:line: message" (or "file: message" when line is 0).
  std::string ToString() const;
};

// Appends to `problems` when it is not null.
void AddProblem(std::vector<Problem>* problems, const std::string& file, int64_t line,
                const std::string& message);

}  // namespace bipm
