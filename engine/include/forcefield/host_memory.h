#pragma once
// Large host buffers that are fast to touch the first time. On the development VM a fresh 1 GiB
// buffer costs 1.5–2.6 s of page faults on first touch in 4 KiB pages, and 0.05–0.3 s in 2 MiB
// transparent huge pages (Linux THP in its default "madvise" mode gives them only to memory that
// asks) — so the first touch, not the copy (0.03 s warm), is what readback, volume creation and
// saving spent their time on. docs/architecture.md ("Host memory") has the measurements.
// Thread safety: pure functions over the memory they are given; any thread.
#include <cstddef>

namespace forcefield {

/// Below this a buffer is left to the allocator's small pages (a huge page would be mostly unused).
inline constexpr std::size_t kHugePageAdviceMinBytes = std::size_t{8} << 20;

/// Asks the kernel to back [p, p + bytes) with transparent huge pages (madvise MADV_HUGEPAGE on
/// the 2 MiB-aligned interior of the range), best effort: returns whether the advice was taken,
/// false for a small range, on a system without THP or for memory that is not anonymous (a
/// driver's device mapping). Call it before the memory is first touched.
bool advise_huge_pages(void* p, std::size_t bytes) noexcept;

}  // namespace forcefield
