// Marching tetrahedra and the binary PLY writer.
#include <gtest/gtest.h>

#include <cstring>
#include <fstream>
#include <map>
#include <numbers>
#include <sstream>

#include <Eigen/Geometry>

#include "figures/mesh.h"
#include "figures_test_support.h"
#include "forcefield/error.h"

namespace forcefield {
namespace {

struct SphereVolume {
  VolumeConfig config;
  Eigen::Vector3d centre{0.003, -0.002, 0.001};
  double radius = 0.123;
  VolumeData data;
};

// 40³ voxels of 1 cm around a sphere of radius 12.3 cm (off-grid centre), μ = 4 cm.
SphereVolume sphere_volume() {
  SphereVolume s;
  s.config.dims = {40, 40, 40};
  s.config.voxel_size_m = 0.01;
  s.config.min_corner_m = {-0.2, -0.2, -0.2};
  s.config.truncation_distance_m = 0.04;
  s.data = test::fill_volume(s.config, [&](const Eigen::Vector3d& p) { return (p - s.centre).norm() - s.radius; });
  return s;
}

TEST(Mesh, SphereIsClosedOrientedAndOnTheSurface) {
  const SphereVolume s = sphere_volume();
  const TriangleMesh mesh = extract_mesh(s.config, s.data);
  ASSERT_GT(mesh.faces.size(), 1000u);
  // Every vertex within half a voxel of the sphere (in fact far closer).
  double worst = 0;
  for (const auto& v : mesh.vertices_W)
    worst = std::max(worst, std::abs((v.cast<double>() - s.centre).norm() - s.radius));
  EXPECT_LT(worst, 0.5 * s.config.voxel_size_m);
  EXPECT_LT(worst, 0.002);
  // Closed 2-manifold: every undirected edge in exactly two faces, every directed edge once
  // (consistent winding), Euler characteristic 2 (a sphere), no unused vertex.
  std::map<std::pair<int32_t, int32_t>, int> undirected, directed;
  std::vector<int> used(mesh.vertices_W.size(), 0);
  for (const auto& f : mesh.faces) {
    for (int e = 0; e < 3; ++e) {
      const int32_t a = f[static_cast<size_t>(e)], b = f[static_cast<size_t>((e + 1) % 3)];
      ASSERT_NE(a, b);
      ++undirected[{std::min(a, b), std::max(a, b)}];
      ++directed[{a, b}];
      used[static_cast<size_t>(a)] = 1;
    }
  }
  for (const auto& [edge, count] : undirected) ASSERT_EQ(count, 2) << edge.first << "-" << edge.second;
  for (const auto& [edge, count] : directed) ASSERT_EQ(count, 1) << edge.first << "->" << edge.second;
  EXPECT_EQ(std::count(used.begin(), used.end(), 0), 0);
  const long long euler = static_cast<long long>(mesh.vertices_W.size()) - static_cast<long long>(undirected.size()) +
                          static_cast<long long>(mesh.faces.size());
  EXPECT_EQ(euler, 2);
  // Outward winding: the enclosed signed volume is the sphere's (+).
  double volume = 0;
  for (const auto& f : mesh.faces) {
    const Eigen::Vector3d a = mesh.vertices_W[static_cast<size_t>(f[0])].cast<double>();
    const Eigen::Vector3d b = mesh.vertices_W[static_cast<size_t>(f[1])].cast<double>();
    const Eigen::Vector3d c = mesh.vertices_W[static_cast<size_t>(f[2])].cast<double>();
    volume += a.dot(b.cross(c)) / 6.0;
  }
  const double exact = 4.0 / 3.0 * std::numbers::pi * std::pow(s.radius, 3);
  EXPECT_NEAR(volume / exact, 1.0, 0.02);
  // Normals point away from the centre.
  int inward = 0;
  for (const auto& f : mesh.faces) {
    const Eigen::Vector3d a = mesh.vertices_W[static_cast<size_t>(f[0])].cast<double>();
    const Eigen::Vector3d b = mesh.vertices_W[static_cast<size_t>(f[1])].cast<double>();
    const Eigen::Vector3d c = mesh.vertices_W[static_cast<size_t>(f[2])].cast<double>();
    inward += (b - a).cross(c - a).dot((a + b + c) / 3.0 - s.centre) < 0;
  }
  EXPECT_EQ(inward, 0);
}

TEST(Mesh, UnobservedVoxelsProduceNoFaces) {
  SphereVolume s = sphere_volume();
  // Unobserve every voxel with i ≥ 20 (centres x ≥ 0.005 m): no cube touching them is meshed.
  for (int64_t i = 20; i < 40; ++i)
    for (int64_t j = 0; j < 40; ++j)
      for (int64_t k = 0; k < 40; ++k) s.data.weight[static_cast<size_t>(s.config.linear_index(i, j, k))] = 0;
  const TriangleMesh half = extract_mesh(s.config, s.data);
  ASSERT_GT(half.faces.size(), 100u);
  const double last_observed_x = s.config.voxel_center_m(19, 0, 0).x();
  for (const auto& v : half.vertices_W) ASSERT_LE(double(v.x()), last_observed_x + 1e-6);
  // Everything unobserved: nothing at all, although tsdf still crosses zero.
  std::fill(s.data.weight.begin(), s.data.weight.end(), 0.0f);
  const TriangleMesh none = extract_mesh(s.config, s.data);
  EXPECT_EQ(none.faces.size(), 0u);
  EXPECT_EQ(none.vertices_W.size(), 0u);
}

TEST(Mesh, BoxOfTheVolumeUsesVolumeCoordinates) {
  const SphereVolume s = sphere_volume();
  // The box [20, 40) × [0, 40) × [0, 40): the x ≥ 0 half of the sphere.
  VolumeData box;
  box.origin = {20, 0, 0};
  box.dims = {20, 40, 40};
  for (int64_t i = 0; i < 20; ++i)
    for (int64_t j = 0; j < 40; ++j)
      for (int64_t k = 0; k < 40; ++k) {
        const auto v = static_cast<size_t>(s.config.linear_index(i + 20, j, k));
        box.tsdf_m.push_back(s.data.tsdf_m[v]);
        box.weight.push_back(s.data.weight[v]);
      }
  const TriangleMesh mesh = extract_mesh(s.config, box);
  ASSERT_GT(mesh.faces.size(), 100u);
  for (const auto& v : mesh.vertices_W) {
    ASSERT_GE(double(v.x()), s.config.voxel_center_m(20, 0, 0).x() - 1e-6);
    ASSERT_NEAR((v.cast<double>() - s.centre).norm(), s.radius, 0.002);
  }
  box.origin = {30, 0, 0};  // sticks out of the volume
  EXPECT_THROW(extract_mesh(s.config, box), Error);
}

TEST(Mesh, PlyHeaderAndBodyParse) {
  test::ScratchDir dir;
  const SphereVolume s = sphere_volume();
  const auto file = dir / "sub" / "sphere.ply";
  const TriangleMesh mesh = write_mesh_ply(file, s.config, s.data);
  std::ifstream in(file, std::ios::binary);
  const std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  const size_t end = bytes.find("end_header\n");
  ASSERT_NE(end, std::string::npos);
  std::istringstream header(bytes.substr(0, end));
  std::vector<std::string> lines;
  for (std::string line; std::getline(header, line);) {
    if (line.rfind("comment", 0) != 0) lines.push_back(line);
  }
  const std::vector<std::string> expected{"ply",
                                          "format binary_little_endian 1.0",
                                          "element vertex " + std::to_string(mesh.vertices_W.size()),
                                          "property float x",
                                          "property float y",
                                          "property float z",
                                          "element face " + std::to_string(mesh.faces.size()),
                                          "property list uchar int vertex_indices"};
  EXPECT_EQ(lines, expected);
  const size_t body = end + std::strlen("end_header\n");
  ASSERT_EQ(bytes.size() - body, 12 * mesh.vertices_W.size() + 13 * mesh.faces.size());
  // Little-endian body (this test host is little-endian, as are all we build for).
  for (size_t v = 0; v < mesh.vertices_W.size(); v += 97) {
    float xyz[3];
    std::memcpy(xyz, bytes.data() + body + 12 * v, 12);
    for (int a = 0; a < 3; ++a) ASSERT_EQ(xyz[a], mesh.vertices_W[v][a]);
  }
  const size_t faces = body + 12 * mesh.vertices_W.size();
  for (size_t f = 0; f < mesh.faces.size(); f += 89) {
    ASSERT_EQ(static_cast<unsigned char>(bytes[faces + 13 * f]), 3u);
    int32_t idx[3];
    std::memcpy(idx, bytes.data() + faces + 13 * f + 1, 12);
    for (int q = 0; q < 3; ++q) ASSERT_EQ(idx[q], mesh.faces[f][static_cast<size_t>(q)]);
  }
}

TEST(Mesh, RejectsBadInput) {
  SphereVolume s = sphere_volume();
  VolumeData bad = s.data;
  bad.weight.pop_back();
  EXPECT_THROW(extract_mesh(s.config, bad), Error);
  MeshOptions options;
  options.iso_m = std::nan("");
  EXPECT_THROW(extract_mesh(s.config, s.data, options), Error);
  EXPECT_THROW(write_ply("/proc/forcefield_cannot_write_here/x.ply", TriangleMesh{}), Error);
}

}  // namespace
}  // namespace forcefield
