#pragma once
// Wall-clock durations for reports and logs.
#include <chrono>

namespace dama {

using Clock = std::chrono::steady_clock;

// Seconds elapsed since `start`.
inline double seconds_since(Clock::time_point start) {
  return std::chrono::duration<double>(Clock::now() - start).count();
}

}  // namespace dama
