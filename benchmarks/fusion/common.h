#pragma once
// bench_fusion's shared vocabulary: the engine names every table and JSON key uses, the harness
// settings more than one file reads, the configure-time peer switches and the one progress printer.
#include <nlohmann/json.hpp>

// Set by benchmarks/CMakeLists.txt on the bench_fusion target; the defaults build without peers.
#ifndef FORCEFIELD_HAVE_KINFU
#define FORCEFIELD_HAVE_KINFU 0
#endif
#ifndef FORCEFIELD_HAVE_OPEN3D
#define FORCEFIELD_HAVE_OPEN3D 0
#endif
#ifndef FORCEFIELD_HAVE_OPENMP
#define FORCEFIELD_HAVE_OPENMP 0
#endif
#ifndef FORCEFIELD_KINFU_NOT_BUILT
#define FORCEFIELD_KINFU_NOT_BUILT "headers not found at configure time"
#endif
#ifndef FORCEFIELD_OPEN3D_NOT_BUILT
#define FORCEFIELD_OPEN3D_NOT_BUILT "headers not found at configure time"
#endif
#ifndef FORCEFIELD_SOURCE_DIR
#define FORCEFIELD_SOURCE_DIR "."
#endif

namespace forcefield {}

namespace bench_fusion {

namespace ff = ::forcefield;
using nlohmann::json;

// Harness settings (not part of the workload: changing them changes run time and precision of
// the figures, not what is measured).
constexpr int kMaxFrames = 72;    // 72 × 5° = the whole orbit
constexpr int kVerifyFrames = 3;  // V = min(N, 3)

const char* const kEngineOurs = "forcefield-gpu";
const char* const kEngineCpu = "cpu-reference";
const char* const kPeerKinfu = "opencv-kinfu";
const char* const kPeerO3dUniform = "open3d-uniform";
const char* const kPeerO3dScalable = "open3d-scalable";

template <typename T>
double to_d(T v) {
  return static_cast<double>(v);
}

// One line on stderr, prefixed with the seconds since the program started (printf format).
void progress(const char* format, ...) __attribute__((format(printf, 1, 2)));

// Host steady_clock in milliseconds (differences only).
double now_ms();

}  // namespace bench_fusion
