#include "robotcar/text_lines.h"

#include <algorithm>

#include "core/error.h"
#include "core/files.h"
#include "robotcar/problems.h"

namespace bipm {

TextLineReader::TextLineReader(const std::filesystem::path& path) : file_(path.string()) {
  std::error_code ec;
  if (!std::filesystem::exists(path, ec)) throw InputError(file_, "file missing");
  if (std::filesystem::is_directory(path, ec))
    throw InputError(file_, "is a directory, not a file");
  in_.open(path, std::ios::binary);
  if (!in_) throw InputError(file_, "cannot open for reading");
}

bool TextLineReader::Next(std::string* line, bool* too_long) {
  line->clear();
  *too_long = false;
  std::streambuf* buffer = in_.rdbuf();
  bool any = false;
  for (;;) {
    const int ch = buffer->sbumpc();
    if (ch == std::char_traits<char>::eof()) break;
    any = true;
    if (ch == '\n') break;
    if (line->size() < kMaxLineLength) {
      line->push_back(static_cast<char>(ch));
    } else {
      *too_long = true;
    }
  }
  if (!any) return false;
  if (!line->empty() && line->back() == '\r') line->pop_back();
  ++line_number_;
  return true;
}

CsvReader::CsvReader(const std::filesystem::path& path,
                     const std::vector<std::string>& required_columns)
    : lines_(path) {
  std::string line;
  bool too_long = false;
  while (lines_.Next(&line, &too_long)) {
    if (too_long) throw InputError(file(), line_number(), "header line too long");
    if (!Trim(line).empty()) break;
  }
  if (Trim(line).empty()) throw InputError(file(), "empty file (no header line)");
  for (const auto& name : SplitString(line, ',')) header_.push_back(Trim(name));
  double number;
  if (!header_.empty() && ParseDouble(header_[0], &number)) {
    throw InputError(file(), line_number(),
                     "no header line (the first line is data; expected columns " +
                         Concat(required_columns.size()) + " named like '" +
                         required_columns.front() + ",...')");
  }
  for (const auto& name : required_columns) {
    if (std::find(header_.begin(), header_.end(), name) == header_.end()) {
      throw InputError(file(), line_number(), "header lacks column '" + name + "'");
    }
  }
}

size_t CsvReader::Column(const std::string& name) const {
  const auto it = std::find(header_.begin(), header_.end(), name);
  BIPM_CHECK(it != header_.end(), file(), ": no column ", name);
  return static_cast<size_t>(it - header_.begin());
}

bool CsvReader::Next(std::vector<std::string>* fields, std::vector<Problem>* problems) {
  std::string line;
  bool too_long = false;
  while (lines_.Next(&line, &too_long)) {
    if (too_long) {
      AddProblem(problems, file(), line_number(), "line too long; row skipped");
      continue;
    }
    if (Trim(line).empty()) continue;
    *fields = SplitString(line, ',');
    if (fields->size() != header_.size()) {
      AddProblem(problems, file(), line_number(),
                 Concat("expected ", header_.size(), " comma-separated fields, got ",
                        fields->size(), "; row skipped"));
      continue;
    }
    return true;
  }
  return false;
}

}  // namespace bipm
