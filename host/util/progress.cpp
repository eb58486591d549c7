#include "util/progress.h"

#include <chrono>
#include <cstdio>
#include <utility>

namespace forcefield {

double now_s() { return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count(); }

Progress::Progress(std::string what, size_t total, bool enabled, double period_s)
    : what_(std::move(what)), total_(total), enabled_(enabled), period_s_(period_s), start_s_(now_s()), last_s_(-1e9) {}

void Progress::update(size_t done) {
  if (!enabled_) return;
  const double t = now_s();
  if (done < total_ && t - last_s_ < period_s_) return;
  last_s_ = t;
  const double elapsed = t - start_s_;
  const double rate = elapsed > 0 ? double(done) / elapsed : 0.0;
  const double left = rate > 0 ? double(total_ - done) / rate : 0.0;
  std::fprintf(stderr, "\r%s %zu/%zu (%.1f/s, %.0f s left)   ", what_.c_str(), done, total_, rate, left);
  if (done >= total_) std::fprintf(stderr, "\n");
  std::fflush(stderr);
}

void progress_message(bool enabled, const std::string& text) {
  if (!enabled) return;
  std::fprintf(stderr, "%s\n", text.c_str());
  std::fflush(stderr);
}

}  // namespace forcefield
