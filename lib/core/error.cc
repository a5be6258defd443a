#include "core/error.h"

namespace bipm {

InputError::InputError(const std::string& file, int64_t line, const std::string& what)
    : Error(Concat(file, ":", line, ": ", what)), file_(file), line_(line) {}

InputError::InputError(const std::string& file, const std::string& what)
    : Error(Concat(file, ": ", what)), file_(file) {}

}  // namespace bipm
