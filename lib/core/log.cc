#include "core/log.h"

#include <atomic>
#include <iostream>
#include <mutex>

namespace bipm {
namespace {
std::atomic<int> g_level{static_cast<int>(LogLevel::kInfo)};
std::mutex g_log_mutex;
}  // namespace

void SetLogLevel(LogLevel level) { g_level = static_cast<int>(level); }
LogLevel GetLogLevel() { return static_cast<LogLevel>(g_level.load()); }

LogLevel ParseLogLevel(const std::string& name) {
  if (name == "debug") return LogLevel::kDebug;
  if (name == "info") return LogLevel::kInfo;
  if (name == "warning") return LogLevel::kWarning;
  if (name == "error") return LogLevel::kError;
  if (name == "quiet") return LogLevel::kQuiet;
  throw Error("unknown log level '" + name + "' (debug|info|warning|error|quiet)");
}

void LogMessage(LogLevel level, const std::string& message) {
  static const char* kTags[] = {"debug", "info", "warning", "error", ""};
  std::lock_guard<std::mutex> lock(g_log_mutex);
  std::cerr << "[" << kTags[static_cast<int>(level)] << "] " << message << "\n";
}

}  // namespace bipm
