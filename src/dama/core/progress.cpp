#include "dama/core/progress.h"

#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <iostream>
#include <sstream>

#include "dama/core/log.h"

namespace dama {
namespace {

std::string format_seconds(double s) {
  if (!std::isfinite(s) || s < 0) return "--:--";
  long total = static_cast<long>(s + 0.5);
  char buf[32];
  if (total >= 3600) {
    std::snprintf(buf, sizeof buf, "%ld:%02ld:%02ld", total / 3600, (total / 60) % 60, total % 60);
  } else {
    std::snprintf(buf, sizeof buf, "%02ld:%02ld", total / 60, total % 60);
  }
  return buf;
}

ProgressObserver& progress_observer() {
  static ProgressObserver observer;
  return observer;
}

}  // namespace

void set_progress_observer(ProgressObserver observer) {
  progress_observer() = std::move(observer);
}

ProgressBar::ProgressBar(std::string stage, long total, double line_interval_s)
    : stage_(std::move(stage)),
      total_(total),
      line_interval_s_(line_interval_s),
      tty_(isatty(STDERR_FILENO) != 0),
      start_(Clock::now()),
      last_draw_(start_) {}

ProgressBar::~ProgressBar() {
  finish();
}

std::string ProgressBar::format_line(const std::string& stage, long done, long total,
                                     double elapsed_s, const Values& values, long resumed_at) {
  std::ostringstream out;
  out << stage << " " << done << "/" << total;
  if (total > 0) out << " (" << static_cast<int>(100.0 * done / total) << "%)";
  const double rate = elapsed_s > 0 ? (done - resumed_at) / elapsed_s : 0.0;
  char buf[64];
  std::snprintf(buf, sizeof buf, " %.2f it/s", rate);
  out << buf;
  const double eta = rate > 0 ? (total - done) / rate : NAN;
  out << " elapsed " << format_seconds(elapsed_s) << " ETA " << format_seconds(eta);
  for (const auto& [name, value] : values) {
    std::snprintf(buf, sizeof buf, " %s=%.4g", name.c_str(), value);
    out << buf;
  }
  return out.str();
}

void ProgressBar::update(long done, const Values& values) {
  // A loop resumed from a checkpoint reports its first iteration as one past the checkpoint's.
  if (done_ < 0) resumed_at_ = std::max(0L, done - 1);
  done_ = done;
  if (!values.empty()) values_ = values;
  if (progress_observer()) progress_observer()(stage_, done, total_, values_);
  if (!log_enabled(LogLevel::kInfo)) return;
  const auto now = Clock::now();
  if (draw_due(now)) {
    last_draw_ = now;
    draw(false);
  }
}

void ProgressBar::update(long done, const std::function<Values()>& read_values) {
  const bool shown = progress_observer() || done >= total_ ||
                     (log_enabled(LogLevel::kInfo) && draw_due(Clock::now()));
  update(done, shown ? read_values() : Values{});
}

bool ProgressBar::draw_due(Clock::time_point now) const {
  const double since_draw = std::chrono::duration<double>(now - last_draw_).count();
  return since_draw >= (tty_ ? 0.1 : line_interval_s_);
}

void ProgressBar::finish() {
  if (finished_) return;
  finished_ = true;
  if (log_enabled(LogLevel::kInfo)) draw(true);
}

void ProgressBar::draw(bool final_line) {
  const double elapsed = std::chrono::duration<double>(Clock::now() - start_).count();
  const std::string line =
      format_line(stage_, std::max(0L, done_), total_, elapsed, values_, resumed_at_);
  if (tty_) {
    std::cerr << "\r\033[2K" << line << (final_line ? "\n" : "") << std::flush;
  } else {
    std::cerr << line << '\n';
  }
}

}  // namespace dama
