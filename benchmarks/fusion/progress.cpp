// The one progress printer of bench_fusion (stderr, seconds since start).
#include <chrono>
#include <cstdarg>
#include <cstdio>

#include "common.h"

namespace bench_fusion {
namespace {
const auto g_start = std::chrono::steady_clock::now();
}  // namespace

void progress(const char* format, ...) {
  const double t = std::chrono::duration<double>(std::chrono::steady_clock::now() - g_start).count();
  std::fprintf(stderr, "[bench %7.1f s] ", t);
  va_list args;
  va_start(args, format);
  std::vfprintf(stderr, format, args);
  va_end(args);
  std::fputc('\n', stderr);
}

double now_ms() {
  return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

}  // namespace bench_fusion
