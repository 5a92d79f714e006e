#pragma once
// Progress bar for long loops, on stderr: stage, i/N, it/s, ETA and a few named values.
// On a terminal it redraws one line; elsewhere (logs, CI) it prints a line every few seconds.
// Silent when the log level is below kInfo (--quiet).
#include <chrono>
#include <functional>
#include <string>
#include <utility>
#include <vector>

namespace dama {

class ProgressBar {
 public:
  using Values = std::vector<std::pair<std::string, double>>;

  ProgressBar(std::string stage, long total, double line_interval_s = 5.0);
  ~ProgressBar();
  ProgressBar(const ProgressBar&) = delete;
  ProgressBar& operator=(const ProgressBar&) = delete;

  // done: iterations completed so far (0..total); values: e.g. {{"loss", 0.12}}.
  void update(long done, const Values& values = {});
  // The same, calling read_values only where the values are shown or observed: on a line that
  // is drawn now, at the last iteration, or with a progress observer set. Loops on a GPU pass
  // their losses this way, since each read waits for the device to finish the step.
  void update(long done, const std::function<Values()>& read_values);
  // Prints the final line once (also called by the destructor).
  void finish();

  // The text of one progress line, for tests and logs. resumed_at: the iterations already done
  // when the clock started (a resumed run), left out of the rate and the ETA.
  static std::string format_line(const std::string& stage, long done, long total, double elapsed_s,
                                 const Values& values, long resumed_at = 0);

 private:
  using Clock = std::chrono::steady_clock;
  bool draw_due(Clock::time_point now) const;
  void draw(bool final_line);

  std::string stage_;
  long total_;
  long done_ = -1;  // no update yet
  long resumed_at_ = 0;
  Values values_;
  double line_interval_s_;
  bool tty_;
  bool finished_ = false;
  Clock::time_point start_;
  Clock::time_point last_draw_;
};

// A process-wide observer of every ProgressBar::update, whatever the log level (the Python
// bindings' progress callbacks): called on the updating thread, between iterations; an exception
// it throws propagates out of the observed loop, which is how a caller stops a long run (its
// checkpoints stay on disk). An empty function removes it.
using ProgressObserver = std::function<void(const std::string& stage, long done, long total,
                                            const ProgressBar::Values& values)>;
void set_progress_observer(ProgressObserver observer);

}  // namespace dama
