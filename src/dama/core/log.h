#pragma once
// Levelled logging to stderr. The level is process-wide (set once by the CLI).
#include <sstream>
#include <string>

namespace dama {

enum class LogLevel { kQuiet = 0, kWarn = 1, kInfo = 2, kVerbose = 3 };

void set_log_level(LogLevel level);
LogLevel log_level();
bool log_enabled(LogLevel level);

// Writes one line "[dama] <message>" (warnings: "dama: warning: <message>") when enabled.
void log_line(LogLevel level, const std::string& message);

namespace detail {
template <typename... Args>
std::string concat(const Args&... args) {
  std::ostringstream out;
  (out << ... << args);
  return out.str();
}
}  // namespace detail

template <typename... Args>
void log_info(const Args&... args) {
  if (log_enabled(LogLevel::kInfo)) log_line(LogLevel::kInfo, detail::concat(args...));
}
template <typename... Args>
void log_warn(const Args&... args) {
  if (log_enabled(LogLevel::kWarn)) log_line(LogLevel::kWarn, detail::concat(args...));
}
template <typename... Args>
void log_verbose(const Args&... args) {
  if (log_enabled(LogLevel::kVerbose)) log_line(LogLevel::kVerbose, detail::concat(args...));
}

}  // namespace dama
