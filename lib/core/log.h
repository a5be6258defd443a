// Minimal levelled logging to stderr; thread safe, one line per message.
#pragma once

#include <string>

#include "core/error.h"

namespace bipm {

enum class LogLevel { kDebug = 0, kInfo = 1, kWarning = 2, kError = 3, kQuiet = 4 };

void SetLogLevel(LogLevel level);
LogLevel GetLogLevel();
// Accepts debug|info|warning|error|quiet.
LogLevel ParseLogLevel(const std::string& name);
void LogMessage(LogLevel level, const std::string& message);

template <typename... Args>
void LogDebug(const Args&... args) {
  if (GetLogLevel() <= LogLevel::kDebug) LogMessage(LogLevel::kDebug, Concat(args...));
}
template <typename... Args>
void LogInfo(const Args&... args) {
  if (GetLogLevel() <= LogLevel::kInfo) LogMessage(LogLevel::kInfo, Concat(args...));
}
template <typename... Args>
void LogWarning(const Args&... args) {
  if (GetLogLevel() <= LogLevel::kWarning) LogMessage(LogLevel::kWarning, Concat(args...));
}
template <typename... Args>
void LogError(const Args&... args) {
  if (GetLogLevel() <= LogLevel::kError) LogMessage(LogLevel::kError, Concat(args...));
}

}  // namespace bipm
