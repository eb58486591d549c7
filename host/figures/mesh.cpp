#include "figures/mesh.h"

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstring>
#include <fstream>
#include <limits>
#include <string>
#include <unordered_map>

#include <Eigen/Geometry>

#include "forcefield/error.h"

namespace forcefield {
namespace {

[[noreturn]] void fail(const std::string& what) { throw Error(ErrorCode::kInvalidArgument, what); }

// Cube corner c = dx | dy << 1 | dz << 2.
constexpr int kAxisBit[3] = {1, 2, 4};

// The 6 tetrahedra around the main diagonal 0 → 7, one per order of the axes.
struct Tet {
  int corner[4];
};
constexpr Tet make_tet(int a, int b) { return {{0, kAxisBit[a], kAxisBit[a] | kAxisBit[b], 7}}; }
constexpr Tet kTets[6] = {make_tet(0, 1), make_tet(0, 2), make_tet(1, 0),
                          make_tet(1, 2), make_tet(2, 0), make_tet(2, 1)};

Eigen::Vector3d corner_offset(int c) { return {double(c & 1), double((c >> 1) & 1), double((c >> 2) & 1)}; }

class Mesher {
 public:
  Mesher(const VolumeConfig& config, const VolumeData& data, const MeshOptions& options)
      : config_(config), data_(data), options_(options) {}

  TriangleMesh run() {
    const auto& d = data_.dims;
    const double mu_limit = config_.truncation_distance_m * (1.0 - 1e-5);
    for (int64_t i = 0; i + 1 < d[0]; ++i) {
      for (int64_t j = 0; j + 1 < d[1]; ++j) {
        for (int64_t k = 0; k + 1 < d[2]; ++k) {
          bool any_in = false, any_out = false, usable = true;
          for (int c = 0; c < 8 && usable; ++c) {
            const auto v = static_cast<size_t>(data_.index(i + (c & 1), j + ((c >> 1) & 1), k + ((c >> 2) & 1)));
            const double w = data_.weight[v];
            const double t = data_.tsdf_m[v];
            if (!(w > options_.min_weight) || !std::isfinite(t)) usable = false;
            if (options_.skip_truncated && std::abs(t) >= mu_limit) usable = false;
            f_[c] = t - options_.iso_m;
            global_[c] = config_.linear_index(data_.origin[0] + i + (c & 1), data_.origin[1] + j + ((c >> 1) & 1),
                                              data_.origin[2] + k + ((c >> 2) & 1));
            (f_[c] < 0 ? any_in : any_out) = true;
          }
          if (!usable || !any_in || !any_out) continue;
          base_ = {i, j, k};
          for (const Tet& tet : kTets) polygonise(tet);
        }
      }
    }
    return std::move(mesh_);
  }

 private:
  // Vertex on the grid edge between cube corners a and b (a inside, b outside or vice versa).
  int32_t edge_vertex(int a, int b) {
    const int64_t ga = global_[a], gb = global_[b];
    const uint64_t n = static_cast<uint64_t>(config_.voxel_count());
    const uint64_t key = static_cast<uint64_t>(std::min(ga, gb)) * n + static_cast<uint64_t>(std::max(ga, gb));
    const auto [it, inserted] = vertex_of_edge_.try_emplace(key, static_cast<int32_t>(mesh_.vertices_W.size()));
    if (inserted) {
      if (mesh_.vertices_W.size() >= size_t(std::numeric_limits<int32_t>::max())) fail("mesh: too many vertices");
      const double t = f_[a] / (f_[a] - f_[b]);  // f_a and f_b differ in sign: no division by 0
      const Eigen::Vector3d pa = position_m(a), pb = position_m(b);
      mesh_.vertices_W.push_back((pa + t * (pb - pa)).cast<float>());
    }
    return it->second;
  }

  Eigen::Vector3d position_m(int c) const {
    return config_.voxel_center_m(data_.origin[0] + base_[0] + (c & 1), data_.origin[1] + base_[1] + ((c >> 1) & 1),
                                  data_.origin[2] + base_[2] + ((c >> 2) & 1));
  }

  // Emits a triangle of grid edges (each a pair of cube corners), wound so that its normal points
  // from the inside corners to the outside ones. The winding is decided on the edge MIDPOINTS
  // (exact lattice geometry, never degenerate), so it is the same for every neighbouring
  // tetrahedron whatever the interpolated positions are.
  void triangle(const int (&e)[3][2], const Eigen::Vector3d& in_to_out) {
    Eigen::Vector3d m[3];
    for (int q = 0; q < 3; ++q) m[q] = 0.5 * (corner_offset(e[q][0]) + corner_offset(e[q][1]));
    const bool flip = (m[1] - m[0]).cross(m[2] - m[0]).dot(in_to_out) < 0;
    std::array<int32_t, 3> face{edge_vertex(e[0][0], e[0][1]), edge_vertex(e[1][0], e[1][1]),
                                edge_vertex(e[2][0], e[2][1])};
    if (flip) std::swap(face[1], face[2]);
    mesh_.faces.push_back(face);
  }

  void polygonise(const Tet& tet) {
    int in[4], out[4], n_in = 0, n_out = 0;
    for (int c : tet.corner) (f_[c] < 0 ? in[n_in++] : out[n_out++]) = c;
    if (n_in == 0 || n_out == 0) return;
    Eigen::Vector3d in_mean = Eigen::Vector3d::Zero(), out_mean = Eigen::Vector3d::Zero();
    for (int q = 0; q < n_in; ++q) in_mean += corner_offset(in[q]) / n_in;
    for (int q = 0; q < n_out; ++q) out_mean += corner_offset(out[q]) / n_out;
    const Eigen::Vector3d in_to_out = out_mean - in_mean;
    if (n_in == 1 || n_out == 1) {
      const int lone = n_in == 1 ? in[0] : out[0];
      const int* others = n_in == 1 ? out : in;
      const int e[3][2] = {{lone, others[0]}, {lone, others[1]}, {lone, others[2]}};
      triangle(e, in_to_out);
      return;
    }
    // Two inside (a, b), two outside (c, d): the quad ac → ad → bd → bc, as two triangles that
    // share the diagonal ac–bd (both decided with the same orientation test).
    const int a = in[0], b = in[1], c = out[0], d = out[1];
    const int t1[3][2] = {{a, c}, {a, d}, {b, d}};
    const int t2[3][2] = {{a, c}, {b, d}, {b, c}};
    triangle(t1, in_to_out);
    triangle(t2, in_to_out);
  }

  const VolumeConfig& config_;
  const VolumeData& data_;
  const MeshOptions& options_;
  double f_[8] = {};
  int64_t global_[8] = {};
  std::array<int64_t, 3> base_{};
  std::unordered_map<uint64_t, int32_t> vertex_of_edge_;
  TriangleMesh mesh_;
};

template <class T>
void append_le(std::string& out, T value) {
  char bytes[sizeof(T)];
  std::memcpy(bytes, &value, sizeof(T));
  if constexpr (std::endian::native == std::endian::big) std::reverse(bytes, bytes + sizeof(T));
  out.append(bytes, sizeof(T));
}

}  // namespace

TriangleMesh extract_mesh(const VolumeConfig& config, const VolumeData& data, const MeshOptions& options) {
  validate(config);
  if (!std::isfinite(options.iso_m) || !std::isfinite(options.min_weight)) {
    fail("mesh: iso_m and min_weight must be finite");
  }
  for (size_t a = 0; a < 3; ++a) {
    if (data.dims[a] <= 0 || data.origin[a] < 0 || data.origin[a] + data.dims[a] > config.dims[a]) {
      fail("mesh: the volume data box lies outside the volume or is empty");
    }
  }
  const size_t n = static_cast<size_t>(data.dims[0] * data.dims[1] * data.dims[2]);
  if (data.tsdf_m.size() != n || data.weight.size() != n) fail("mesh: tsdf/weight sizes differ from the box dims");
  return Mesher(config, data, options).run();
}

void write_ply(const std::filesystem::path& ply_file, const TriangleMesh& mesh) {
  std::string out;
  out += "ply\nformat binary_little_endian 1.0\n";
  out += "comment forcefield TSDF zero crossing (marching tetrahedra); world frame, metres\n";
  out += "element vertex " + std::to_string(mesh.vertices_W.size()) + "\n";
  out += "property float x\nproperty float y\nproperty float z\n";
  out += "element face " + std::to_string(mesh.faces.size()) + "\n";
  out += "property list uchar int vertex_indices\nend_header\n";
  out.reserve(out.size() + 12 * mesh.vertices_W.size() + 13 * mesh.faces.size());
  for (const Eigen::Vector3f& v : mesh.vertices_W) {
    for (int a = 0; a < 3; ++a) append_le<float>(out, v[a]);
  }
  for (const auto& f : mesh.faces) {
    out.push_back(static_cast<char>(3));
    for (int32_t index : f) append_le<int32_t>(out, index);
  }
  std::error_code ec;
  if (ply_file.has_parent_path()) std::filesystem::create_directories(ply_file.parent_path(), ec);
  std::ofstream file(ply_file, std::ios::binary | std::ios::trunc);
  if (!file) throw Error(ErrorCode::kIo, ply_file.string() + ": cannot open for writing");
  file.write(out.data(), static_cast<std::streamsize>(out.size()));
  file.close();
  if (!file) throw Error(ErrorCode::kIo, ply_file.string() + ": write failed");
}

TriangleMesh write_mesh_ply(const std::filesystem::path& ply_file, const VolumeConfig& config, const VolumeData& data,
                            const MeshOptions& options) {
  TriangleMesh mesh = extract_mesh(config, data, options);
  write_ply(ply_file, mesh);
  return mesh;
}

}  // namespace forcefield
