#pragma once
// Number formatting shared by the demo's findings and its writers (internal to host/demo).
#include <string>

namespace forcefield::demo {

/// printf into a std::string (at most 1023 characters).
std::string format(const char* fmt, ...) __attribute__((format(printf, 1, 2)));

/// A number for a table: `decimals` places, "n/a" for NaN.
std::string num(double v, int decimals);

}  // namespace forcefield::demo
