#include "robotcar/problems.h"

#include "core/error.h"

namespace bipm {

std::string Problem::ToString() const {
  if (line > 0) return Concat(file, ":", line, ": ", message);
  return Concat(file, ": ", message);
}

void AddProblem(std::vector<Problem>* problems, const std::string& file, int64_t line,
                const std::string& message) {
  if (problems != nullptr) problems->push_back(Problem{file, line, message});
}

}  // namespace bipm
