#pragma once
// The interleaved repeats of bench_fusion (--repeats R): the figures the ratios come from.
//
// Why: on the shared 2-vCPU VM the same build runs a case at one of two speeds from one minute
// to the next (36 vs 54 ms per frame measured on one view), so cases timed one after another —
// average, then minimum, then exp, then the peers — compare minutes, not engines; one scheme once
// ran 1.8× slower than the others in the same run (issue 14). Here every engine of a size (each
// of our scheme × storage cases and each peer verified at that size) holds its own volume, and
// frame f goes to all of them before frame f + 1 goes to any, in an order that rotates with f
// and the repeat, so every engine sees the same minutes. A repeat is R fresh sequences of the
// frames (volumes reset, one untimed warm-up frame first). Per repeat and engine the figure is
// the median host wall ms per frame (with libgomp's passive wait policy, main.cpp: else Open3D's
// spinning workers slowed the engine timed after it, our average case); the ratio fastest-peer ÷
// ours is taken within each repeat (the fastest peer of that repeat), and the report gives the
// median and the min–max across repeats.
#include <vector>

#include "common.h"
#include "forcefield/engine.h"
#include "options.h"
#include "peer.h"
#include "workload.h"

namespace bench_fusion {

// Runs the interleaved repeats for size n. `cases` is the run's cases array so far: only our
// cases and peers that passed their verification at this size take part. Returns the JSON of
// the phase (engines, per-repeat figures, ratios); progress on stderr.
json run_interleaved(ff::Engine& engine, const Options& o, const Workload& w, int64_t n, const json& cases,
                     std::vector<PeerSlot>& peers);

}  // namespace bench_fusion
