// Line-by-line reading of text inputs with a cap on line length, so that a
// binary or corrupt file cannot make a reader allocate without bound.
#pragma once

#include <cstdint>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "robotcar/problems.h"

namespace bipm {

class TextLineReader {
 public:
  static constexpr size_t kMaxLineLength = 4096;
  // Throws InputError when the file is missing or cannot be opened.
  explicit TextLineReader(const std::filesystem::path& path);
  // Next line without its terminator (and without a trailing '\r'). Returns
  // false at end of file. *too_long is set when the line exceeded
  // kMaxLineLength; its excess is discarded.
  bool Next(std::string* line, bool* too_long);
  int64_t line_number() const { return line_number_; }
  const std::string& file() const { return file_; }

 private:
  std::ifstream in_;
  std::string file_;
  int64_t line_number_ = 0;
};

// A CSV file whose header names its columns. Columns are looked up by name so
// that extra or reordered columns are tolerated.
class CsvReader {
 public:
  // Reads the header; throws InputError when the file is missing, empty, has
  // no header line, or lacks one of `required_columns`.
  CsvReader(const std::filesystem::path& path, const std::vector<std::string>& required_columns);
  // Next non-empty data row split on ','. Rows with the wrong number of
  // fields or overlong lines are reported to *problems and skipped.
  bool Next(std::vector<std::string>* fields, std::vector<Problem>* problems);
  // Index of a column named in the constructor's required_columns.
  size_t Column(const std::string& name) const;
  int64_t line_number() const { return lines_.line_number(); }
  const std::string& file() const { return lines_.file(); }

 private:
  TextLineReader lines_;
  std::vector<std::string> header_;
};

}  // namespace bipm
