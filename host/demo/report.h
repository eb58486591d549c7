#pragma once
// The demo's outputs (internal to host/demo): results.csv, report.md, fig_slices.png (Fig. 2) and
// fig_forces.png (Fig. 3), written from run_demo()'s result; the measures they show come from the
// result and demo/findings.h. Each throws Error{kIo} naming the file when it cannot be written.

#include <filesystem>

#include "demo/experiment.h"

namespace forcefield::demo {

/// Fig. 2: result.slices (analytic, twin, average, minimum, exp n = 1, 3, 5) on one colour scale
/// ±μ with a colour bar in metres, four to a row; the control points lying in the slice plane
/// are marked with their numbers.
void write_slice_figure(const std::filesystem::path& png_file, const DemoResult& result);

/// Fig. 3: four bar charts in one PNG, 2 × 2: cosine similarity (top) and norm difference
/// ‖F‖ − ‖F_ref‖ in 1/m (bottom) per position and scheme, against the twin (left, the paper's
/// reference) and against the analytic scene (right, with the twin as one more series).
void write_force_figure(const std::filesystem::path& png_file, const DemoResult& result);

/// One row per (scheme, position) plus the analytic reference rows; header in report.cpp.
void write_results_csv(const std::filesystem::path& csv_file, const DemoResult& result);

/// The tables, the settings, the device, the wall time and compare_with_paper()'s findings.
void write_report_md(const std::filesystem::path& md_file, const DemoResult& result, const DemoOptions& options);

/// All into options.out_dir: fig_slices.png, fig_forces.png, results.csv, fig_study.png,
/// study.csv, study_points.csv, then report.md,
/// each added to result.files. The time taken by the first three is added to result.wall_s, so
/// that the report's wall time covers everything but writing itself.
void write_outputs(DemoResult& result, const DemoOptions& options);

}  // namespace forcefield::demo
