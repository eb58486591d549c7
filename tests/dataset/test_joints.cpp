// joints.txt: parsing, its errors naming file and line, and association with depth timestamps.
#include <gtest/gtest.h>

#include <cmath>
#include <vector>

#include "dataset/joints.h"
#include "forcefield/error.h"
#include "temp_dir.h"

namespace forcefield {
namespace {

using test::error_message;
using test::TempDir;
using test::write_text;

TEST(JointStates, ReadsStatesSkippingCommentsAndBlankLines) {
  TempDir dir;
  write_text(dir / "joints.txt",
             "\xEF\xBB\xBF# timestamp q1 q2 q3 q4 q5 q6 q7\n"
             "\n"
             "1.00 0 -0.785398 0 -2.356194 0 1.570796 0.785398\r\n"
             "   # a comment after blanks\n"
             "1.05\t0.1\t0.2\t0.3\t-0.4\t0.5\t0.6\t0.7\n"
             "1.10,1,2,3,-1,-2,-3,0\n");
  const JointStates s = load_joint_states(dir / "joints.txt");
  ASSERT_EQ(s.timestamps_s.size(), 3u);
  EXPECT_EQ(s.timestamps_s, (std::vector<double>{1.00, 1.05, 1.10}));
  EXPECT_EQ(s.q_rad[0][3], -2.356194);
  EXPECT_EQ(s.q_rad[1][6], 0.7);
  EXPECT_EQ(s.q_rad[2][5], -3.0);
  EXPECT_EQ(s.file, dir / "joints.txt");
}

TEST(JointStates, ErrorsNameTheFileAndLine) {
  TempDir dir;
  const auto file = dir / "joints.txt";
  const std::string ok = "# header\n1.0 0 0 0 -1 0 1 0\n";
  struct Case {
    std::string text, expected;
  };
  const std::vector<Case> cases{
      {ok + "1.1 0 0 0 -1 0 1\n", ", line 3: expected 'timestamp q1 q2 q3 q4 q5 q6 q7', got 7 fields"},
      {ok + "1.1 0 0 0 -1 0 1 0 5\n", ", line 3: expected 'timestamp q1 q2 q3 q4 q5 q6 q7', got 9 fields"},
      {ok + "1.1 0 0 0 nan 0 1 0\n", ", line 3: q4 'nan' is not a finite number"},
      {ok + "1.1 0 0 0 -1 0 inf 0\n", ", line 3: q6 'inf' is not a finite number"},
      {ok + "1.1 0 x 0 -1 0 1 0\n", ", line 3: q2 'x' is not a finite number"},
      {ok + "t 0 0 0 -1 0 1 0\n", ", line 3: timestamp 't' is not a finite number"},
      {ok + "1.0 0 0 0 -1 0 1 0\n",
       ", line 3: timestamp 1.0 is not after the previous state's (timestamps must increase strictly)"},
      {ok + "\n0.5 0 0 0 -1 0 1 0\n",
       ", line 4: timestamp 0.5 is not after the previous state's (timestamps must increase strictly)"},
      {"# only a comment\n\n", ": lists no joint states"},
  };
  for (const Case& c : cases) {
    write_text(file, c.text);
    const std::string message = error_message([&] { load_joint_states(file); }, ErrorCode::kDataset);
    EXPECT_EQ(message, file.string() + c.expected) << c.text;
  }
  EXPECT_HAS_SUBSTR(error_message([&] { load_joint_states(dir / "missing.txt"); }, ErrorCode::kDataset),
                    (dir / "missing.txt").string());
}

TEST(JointStates, OptionalFileBesideTheDataset) {
  TempDir dir;
  EXPECT_FALSE(load_optional_joint_states(dir.path()));
  write_text(dir / "joints.txt", "2.0 0 0 0 -1 0 1 0\n");
  const auto s = load_optional_joint_states(dir.path());
  ASSERT_TRUE(s);
  EXPECT_EQ(s->timestamps_s.size(), 1u);
  std::filesystem::remove(dir / "joints.txt");
  std::filesystem::create_directories(dir / "joints.txt");  // present but a directory: an error
  error_message([&] { load_optional_joint_states(dir.path()); }, ErrorCode::kDataset);
}

TEST(JointStates, AssociatesByTimestampLikeDepthAndPoses) {
  JointStates s;
  s.timestamps_s = {1.000, 1.030, 1.061, 1.100, 1.200};
  s.q_rad.assign(s.timestamps_s.size(), JointAngles::Zero());
  // Depth at 1.005 → 1.000 (5 ms); 1.045 is 15 ms from 1.030 and 16 ms from 1.061 → 1.030;
  // 1.065 → 1.061; 1.150 is 50 ms from both neighbours → none; 1.2199 → 1.200 (19.9 ms < 20 ms);
  // 1.3 → none.
  const std::vector<double> depth{1.005, 1.045, 1.065, 1.150, 1.2199, 1.3};
  const auto a = associate_joint_states(depth, s);
  ASSERT_EQ(a.size(), depth.size());
  EXPECT_EQ(a[0], std::optional<size_t>(0));
  EXPECT_EQ(a[1], std::optional<size_t>(1));
  EXPECT_EQ(a[2], std::optional<size_t>(2));
  EXPECT_FALSE(a[3]);
  EXPECT_EQ(a[4], std::optional<size_t>(4));
  EXPECT_FALSE(a[5]);
  // Each state is used at most once: two depth frames near one state, the nearer one gets it.
  const auto b = associate_joint_states(std::vector<double>{1.098, 1.101}, s);
  EXPECT_FALSE(b[0]);
  EXPECT_EQ(b[1], std::optional<size_t>(3));
  // Exactly at the bound is not associated (|Δt| < max, strictly; values exact in binary).
  JointStates two;
  two.timestamps_s = {1.0, 2.0};
  two.q_rad.assign(2, JointAngles::Zero());
  EXPECT_FALSE(associate_joint_states(std::vector<double>{1.5}, two, 0.5)[0]);
  EXPECT_EQ(associate_joint_states(std::vector<double>{1.5}, two, 0.5000001)[0], std::optional<size_t>(0));
}

}  // namespace
}  // namespace forcefield
