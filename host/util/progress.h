#pragma once
// The one progress printer of the host programs (forcefield fuse, render, simulate, demo): a line
// on stderr rewritten in place ("\r"), and the wall clock the lines and the timings use.
#include <cstddef>
#include <string>

namespace forcefield {

/// Seconds on the steady clock (for differences only).
double now_s();

/// "<what> <done>/<total> (<rate>/s, <eta> s left)" on stderr, rewritten in place: on the first
/// update, then at most every `period_s` seconds, and on the last item (which ends the line).
/// A disabled printer prints nothing.
class Progress {
 public:
  Progress(std::string what, size_t total, bool enabled = true, double period_s = 1.0);
  void update(size_t done);

 private:
  std::string what_;
  size_t total_;
  bool enabled_;
  double period_s_;
  double start_s_, last_s_;
};

/// One status line on stderr (flushed at once), when `enabled`.
void progress_message(bool enabled, const std::string& text);

}  // namespace forcefield
