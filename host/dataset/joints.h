#pragma once
// The robot's joint states beside a TUM dataset (issue 15): an optional <dir>/joints.txt,
//
//   # timestamp q1 q2 q3 q4 q5 q6 q7
//   1305031102.175304 0 -0.785398 0 -2.356194 0 1.570796 0.785398
//
// one state per line: a timestamp in seconds (the clock of depth.txt and groundtruth.txt) and
// the seven joint angles of the Panda in radians (control/panda.h's order, joint 1 first).
// '#' comment lines and blank lines are skipped, fields are separated by spaces, tabs or commas
// (as in the other TUM files, io_detail::read_table). Every line must hold exactly 8 finite
// numbers and the timestamps must increase strictly from line to line; anything else is
// Error{kDataset} naming the file and line ("<file>, line <n>: …"), as is a missing file given
// explicitly or a file without states. Joint states are associated with depth frames by
// timestamp exactly as depth and poses are (associate_timestamps, |Δt| < kTumMaxTimeDifference_s).
//
// Threading: free functions without shared state; safe to call from any thread.

#include <cstddef>
#include <filesystem>
#include <optional>
#include <span>
#include <vector>

#include <Eigen/Core>

#include "dataset/tum_dataset.h"

namespace forcefield {

inline constexpr int kJointStateJoints = 7;
using JointAngles = Eigen::Matrix<double, kJointStateJoints, 1>;  // radians, joint 1 first

struct JointStates {
  std::filesystem::path file;
  std::vector<double> timestamps_s;  // strictly increasing
  std::vector<JointAngles> q_rad;    // one per timestamp
};

/// Reads a joints file (format above).
JointStates load_joint_states(const std::filesystem::path& joints_txt);

/// <dir>/joints.txt if it exists (load_joint_states), nothing if there is no such entry. A
/// joints.txt that exists but is not a regular file is Error{kDataset}.
std::optional<JointStates> load_optional_joint_states(const std::filesystem::path& dataset_dir);

/// For each depth timestamp, the index into `states` of its associated joint state, or nothing
/// when no state lies within max_difference_s (associate_timestamps: greedy by |Δt|, each state
/// used at most once — as depth frames and poses are paired).
std::vector<std::optional<size_t>> associate_joint_states(std::span<const double> depth_timestamps_s,
                                                          const JointStates& states,
                                                          double max_difference_s = kTumMaxTimeDifference_s);

}  // namespace forcefield
