// File helpers. Every output goes through WriteFileAtomic: a crash or a full
// disk leaves either the old file or the new one, never half of one.
#pragma once

#include <cstdint>
#include <filesystem>
#include <functional>
#include <string>
#include <vector>

namespace bipm {

namespace fs = std::filesystem;

// Reads a whole file; throws InputError naming the file on failure.
std::string ReadFileToString(const fs::path& path);
std::vector<uint8_t> ReadFileBytes(const fs::path& path);

// Writes `bytes` to a temporary sibling, fsyncs and renames it over `path`.
void WriteFileAtomic(const fs::path& path, const void* data, size_t size);
void WriteFileAtomic(const fs::path& path, const std::string& bytes);
void CreateDirectories(const fs::path& dir);

// Splits a text line on a delimiter, keeping empty fields.
std::vector<std::string> SplitString(const std::string& line, char delimiter);
// Strips leading and trailing whitespace (including a Windows '\r').
std::string Trim(const std::string& text);
// Joins parts with a separator between them.
std::string JoinStrings(const std::vector<std::string>& parts, const std::string& separator);
// Quotes a CSV field (RFC 4180) when it holds a comma, quote or newline.
std::string CsvField(const std::string& text);
// Strict number parsing: the whole field must be a finite number.
bool ParseDouble(const std::string& field, double* value);
bool ParseInt64(const std::string& field, int64_t* value);

// For tests and fault injection: when set, WriteFileAtomic calls it before the
// rename and fails if it returns false (simulates a full disk).
void SetWriteFaultHook(std::function<bool(const fs::path&)> hook);
// The environment variable BIPM_FAIL_WRITES_AFTER=N does the same for whole
// commands: the first N writes of the process succeed, every later one fails.

}  // namespace bipm
