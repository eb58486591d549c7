// joints.txt beside a TUM dataset (see joints.h).
#include "dataset/joints.h"

#include <string>
#include <system_error>

#include "dataset/io_detail.h"
#include "forcefield/error.h"

namespace forcefield {

JointStates load_joint_states(const std::filesystem::path& joints_txt) {
  JointStates states;
  states.file = joints_txt;
  static constexpr const char* kNames[1 + kJointStateJoints] = {"timestamp", "q1", "q2", "q3", "q4", "q5", "q6", "q7"};
  for (const io_detail::TableRow& row : io_detail::read_table(joints_txt)) {
    if (row.fields.size() != 1 + kJointStateJoints) {
      io_detail::fail_line(
          joints_txt, row.line,
          "expected 'timestamp q1 q2 q3 q4 q5 q6 q7', got " + std::to_string(row.fields.size()) + " fields");
    }
    const double t = io_detail::parse_double(row.fields[0], joints_txt, row.line, kNames[0]);
    JointAngles q;
    for (int k = 0; k < kJointStateJoints; ++k) {
      q[k] = io_detail::parse_double(row.fields[static_cast<size_t>(k) + 1], joints_txt, row.line,
                                     kNames[static_cast<size_t>(k) + 1]);
    }
    if (!states.timestamps_s.empty() && !(t > states.timestamps_s.back())) {
      io_detail::fail_line(
          joints_txt, row.line,
          "timestamp " + row.fields[0] + " is not after the previous state's (timestamps must " + "increase strictly)");
    }
    states.timestamps_s.push_back(t);
    states.q_rad.push_back(q);
  }
  if (states.timestamps_s.empty()) io_detail::fail(ErrorCode::kDataset, joints_txt, "lists no joint states");
  return states;
}

std::optional<JointStates> load_optional_joint_states(const std::filesystem::path& dataset_dir) {
  const std::filesystem::path file = dataset_dir / "joints.txt";
  std::error_code ec;
  if (!std::filesystem::exists(std::filesystem::symlink_status(file, ec))) return std::nullopt;
  return load_joint_states(file);
}

std::vector<std::optional<size_t>> associate_joint_states(std::span<const double> depth_timestamps_s,
                                                          const JointStates& states, double max_difference_s) {
  std::vector<std::optional<size_t>> out(depth_timestamps_s.size());
  for (const auto& [i, j] : associate_timestamps(depth_timestamps_s, states.timestamps_s, max_difference_s)) {
    out[i] = j;
  }
  return out;
}

}  // namespace forcefield
