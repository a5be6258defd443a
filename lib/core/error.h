// Errors carry where they came from (file, line or frame) so that a user can
// find the bad input without a debugger.
#pragma once

#include <cstdint>
#include <sstream>
#include <stdexcept>
#include <string>

namespace bipm {

// Any failure the user must act on. what() is one line, fit for the CLI.
class Error : public std::runtime_error {
 public:
  explicit Error(const std::string& message) : std::runtime_error(message) {}
};

// Bad content in an input file; the message names file and line (1-based).
class InputError : public Error {
 public:
  InputError(const std::string& file, int64_t line, const std::string& what);
  InputError(const std::string& file, const std::string& what);
  const std::string& file() const { return file_; }
  int64_t line() const { return line_; }

 private:
  std::string file_;
  int64_t line_ = 0;
};

// Builds a message from streamable parts: Concat("frame ", ts, " missing").
template <typename... Args>
std::string Concat(const Args&... args) {
  std::ostringstream out;
  (out << ... << args);
  return out.str();
}

#define BIPM_CHECK(cond, ...)                                      \
  do {                                                             \
    if (!(cond)) throw ::bipm::Error(::bipm::Concat(__VA_ARGS__)); \
  } while (0)

}  // namespace bipm
