#pragma once
// Control-point files of `forcefield query`: CSV, one point per line, `x,y,z` in the world frame W,
// metres. Read strictly, so that what is computed is exactly what the file says:
//
//   - a UTF-8 byte-order mark at the start is skipped; lines end in LF or CR LF;
//   - blank lines and lines whose first non-blank character is '#' are skipped;
//   - the first other line may be a header, recognised only by its names: `x,y,z`
//     (case-insensitive, spaces or tabs around the names allowed) — any other first line is data;
//   - every data line has exactly 3 comma-separated fields, each a finite decimal number
//     (std::from_chars, an optional leading '+', spaces or tabs around it) with nothing after it;
//   - at least 1 and at most kMaxControlPoints (the force query's limit) points.
//
// Every violation is Error{kDataset} naming the file and, where there is one, "line N" and the
// offending field; nothing is guessed, skipped or rounded.
//
// Threading: free functions without shared state; safe to call from any thread.

#include <cstddef>
#include <filesystem>
#include <string_view>
#include <vector>

#include <Eigen/Core>

#include "forcefield/force.h"

namespace forcefield {

/// Largest control-point file read, bytes: kMaxControlPoints lines of three round-trip doubles
/// are under 80 KiB, so 16 MiB leaves room for any comments while a wrong file (a volume, a log)
/// is refused before it is read into memory.
inline constexpr std::size_t kMaxPointsCsvBytes = std::size_t{16} << 20;

/// Parses control points from CSV text (format above). `file` only names the source in messages.
/// Returns the points in file order (world frame, metres), 1 … kMaxControlPoints of them.
std::vector<Eigen::Vector3d> parse_points_csv(std::string_view text, const std::filesystem::path& file);

/// Reads and parses a control-point file. Error{kDataset} naming the file when it is missing, a
/// directory, not a regular file, larger than kMaxPointsCsvBytes or unreadable, and as
/// parse_points_csv for its content.
std::vector<Eigen::Vector3d> read_points_csv(const std::filesystem::path& file);

}  // namespace forcefield
