#include "dama/core/log.h"

#include <atomic>
#include <iostream>
#include <mutex>

namespace dama {
namespace {
std::atomic<int> g_level{static_cast<int>(LogLevel::kInfo)};
std::mutex g_stderr_mutex;
}  // namespace

void set_log_level(LogLevel level) {
  g_level = static_cast<int>(level);
}
LogLevel log_level() {
  return static_cast<LogLevel>(g_level.load());
}
bool log_enabled(LogLevel level) {
  return static_cast<int>(level) <= g_level.load();
}

void log_line(LogLevel level, const std::string& message) {
  std::lock_guard<std::mutex> lock(g_stderr_mutex);
  if (level == LogLevel::kWarn) {
    std::cerr << "dama: warning: " << message << '\n';
  } else {
    std::cerr << "[dama] " << message << '\n';
  }
}

}  // namespace dama
