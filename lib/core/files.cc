#include "core/files.h"

#include <fcntl.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <mutex>
#include <sstream>
#include <thread>

#include "core/error.h"

namespace bipm {
namespace {
std::mutex g_hook_mutex;
std::function<bool(const fs::path&)> g_write_fault_hook;
std::atomic<uint64_t> g_temp_counter{0};

// Fault injection for whole-command tests (tests/reliability):
// BIPM_FAIL_WRITES_AFTER=N lets the first N WriteFileAtomic calls of the
// process succeed and fails every later one as if the disk were full.
bool EnvWriteFault() {
  static const long long limit = [] {
    const char* value = std::getenv("BIPM_FAIL_WRITES_AFTER");
    return value != nullptr ? std::atoll(value) : -1LL;
  }();
  static std::atomic<long long> writes{0};
  return limit >= 0 && writes.fetch_add(1) >= limit;
}
}  // namespace

std::string ReadFileToString(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw InputError(path.string(), "cannot open for reading");
  std::ostringstream out;
  out << in.rdbuf();
  if (in.bad()) throw InputError(path.string(), "read error");
  return out.str();
}

std::vector<uint8_t> ReadFileBytes(const fs::path& path) {
  const std::string text = ReadFileToString(path);
  return std::vector<uint8_t>(text.begin(), text.end());
}

void SetWriteFaultHook(std::function<bool(const fs::path&)> hook) {
  std::lock_guard<std::mutex> lock(g_hook_mutex);
  g_write_fault_hook = std::move(hook);
}

void WriteFileAtomic(const fs::path& path, const void* data, size_t size) {
  const fs::path dir = path.has_parent_path() ? path.parent_path() : fs::path(".");
  const std::string temp_name =
      Concat(".", path.filename().string(), ".tmp.", ::getpid(), ".", g_temp_counter.fetch_add(1));
  const fs::path temp = dir / temp_name;
  const int fd = ::open(temp.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd < 0) {
    throw Error(Concat(path.string(), ": cannot create temporary file: ", std::strerror(errno)));
  }
  const auto* bytes = static_cast<const char*>(data);
  size_t written = 0;
  while (written < size) {
    const ssize_t n = ::write(fd, bytes + written, size - written);
    if (n < 0) {
      if (errno == EINTR) continue;
      const int saved = errno;
      ::close(fd);
      ::unlink(temp.c_str());
      throw Error(Concat(path.string(), ": write failed: ", std::strerror(saved)));
    }
    written += static_cast<size_t>(n);
  }
  bool fault = false;
  {
    std::lock_guard<std::mutex> lock(g_hook_mutex);
    if (g_write_fault_hook && !g_write_fault_hook(path)) fault = true;
  }
  if (EnvWriteFault()) fault = true;
  if (fault || ::fsync(fd) != 0) {
    const int saved = fault ? ENOSPC : errno;
    ::close(fd);
    ::unlink(temp.c_str());
    throw Error(Concat(path.string(), ": write failed: ", std::strerror(saved)));
  }
  if (::close(fd) != 0) {
    const int saved = errno;
    ::unlink(temp.c_str());
    throw Error(Concat(path.string(), ": close failed: ", std::strerror(saved)));
  }
  if (::rename(temp.c_str(), path.c_str()) != 0) {
    const int saved = errno;
    ::unlink(temp.c_str());
    throw Error(Concat(path.string(), ": rename failed: ", std::strerror(saved)));
  }
}

void WriteFileAtomic(const fs::path& path, const std::string& bytes) {
  WriteFileAtomic(path, bytes.data(), bytes.size());
}

void CreateDirectories(const fs::path& dir) {
  std::error_code ec;
  fs::create_directories(dir, ec);
  if (ec) throw Error(Concat(dir.string(), ": cannot create directory: ", ec.message()));
}

std::vector<std::string> SplitString(const std::string& line, char delimiter) {
  std::vector<std::string> fields;
  std::string current;
  for (char ch : line) {
    if (ch == delimiter) {
      fields.push_back(current);
      current.clear();
    } else {
      current.push_back(ch);
    }
  }
  fields.push_back(current);
  return fields;
}

std::string Trim(const std::string& text) {
  const char* kSpace = " \t\r\n";
  const size_t begin = text.find_first_not_of(kSpace);
  if (begin == std::string::npos) return "";
  const size_t end = text.find_last_not_of(kSpace);
  return text.substr(begin, end - begin + 1);
}

std::string JoinStrings(const std::vector<std::string>& parts, const std::string& separator) {
  std::string out;
  for (size_t i = 0; i < parts.size(); ++i) out += (i ? separator : "") + parts[i];
  return out;
}

std::string CsvField(const std::string& text) {
  if (text.find_first_of(",\"\n") == std::string::npos) return text;
  std::string quoted = "\"";
  for (char c : text) {
    if (c == '"') quoted += '"';
    quoted += c;
  }
  return quoted + "\"";
}

bool ParseDouble(const std::string& field, double* value) {
  const std::string trimmed = Trim(field);
  if (trimmed.empty()) return false;
  char* end = nullptr;
  errno = 0;
  const double parsed = std::strtod(trimmed.c_str(), &end);
  if (end != trimmed.c_str() + trimmed.size() || errno == ERANGE || !std::isfinite(parsed)) {
    return false;
  }
  *value = parsed;
  return true;
}

bool ParseInt64(const std::string& field, int64_t* value) {
  const std::string trimmed = Trim(field);
  if (trimmed.empty()) return false;
  char* end = nullptr;
  errno = 0;
  const long long parsed = std::strtoll(trimmed.c_str(), &end, 10);
  if (end != trimmed.c_str() + trimmed.size() || errno == ERANGE) return false;
  *value = static_cast<int64_t>(parsed);
  return true;
}

}  // namespace bipm
