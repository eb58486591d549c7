#include "demo/text.h"

#include <cmath>
#include <cstdarg>
#include <cstdio>

namespace forcefield::demo {

std::string format(const char* fmt, ...) {
  char buffer[1024];
  va_list args;
  va_start(args, fmt);
  std::vsnprintf(buffer, sizeof buffer, fmt, args);
  va_end(args);
  return buffer;
}

std::string num(double v, int decimals) {
  if (!std::isfinite(v)) return "n/a";
  return format("%.*f", decimals, v);
}

}  // namespace forcefield::demo
