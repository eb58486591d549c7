#pragma once
// The one parallel loop of the project (host-side work: rendering rows, scoring voxels, peers'
// set-up in the benchmarks). Thread safety: parallel_for blocks the caller until every chunk
// has run; `body` is called concurrently from up to `max_threads` threads (the caller's among
// them) on disjoint chunks and must not share writable state without its own synchronisation.
// Deterministic: the chunks are fixed by (begin, end, threads), not by timing.
#include <algorithm>
#include <cstdint>
#include <thread>
#include <vector>

namespace forcefield {

/// Threads to use: std::thread::hardware_concurrency() clamped to [1, max_threads].
inline int parallel_threads(int max_threads = 8) {
  const int hw = static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
  return std::clamp(hw, 1, std::max(1, max_threads));
}

/// Splits [begin, end) into `threads` contiguous chunks (chunk t is [begin + n·t/T, begin +
/// n·(t+1)/T)) and runs body(chunk_begin, chunk_end, t) for each, chunk 0 on the calling thread.
/// Nothing runs when end <= begin; threads is clamped to [1, end − begin].
template <typename Body>
void parallel_for_chunks(int64_t begin, int64_t end, int threads, Body&& body) {
  const int64_t n = end - begin;
  if (n <= 0) return;
  const int t_count = static_cast<int>(std::clamp<int64_t>(threads, 1, n));
  std::vector<std::thread> workers;
  workers.reserve(static_cast<size_t>(t_count - 1));
  for (int t = 1; t < t_count; ++t) {
    workers.emplace_back([&, t] { body(begin + n * t / t_count, begin + n * (t + 1) / t_count, t); });
  }
  body(begin, begin + n / t_count, 0);
  for (std::thread& w : workers) w.join();
}

}  // namespace forcefield
