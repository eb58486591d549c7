#pragma once
// A triangle mesh of a TSDF's zero crossing, written as binary PLY (MeshLab, Open3D, Blender).
//
// Method: marching TETRAHEDRA, not marching cubes (no case tables). The grid of voxel centres is
// cut into cubes of 2×2×2 neighbouring voxels; each cube is split into the 6 tetrahedra that
// share its main diagonal, corner (0,0,0) → (1,1,1): for every order (a, b, c) of the axes x, y, z
// the tetrahedron (0, e_a, e_a + e_b, e_a + e_b + e_c). This split is the same in every cube, so
// the triangles on a face shared by two cubes meet edge to edge and the surface has no cracks.
// In a tetrahedron a corner is inside when tsdf − iso < 0; with one corner on its own the surface
// is one triangle, with two and two a quad (two triangles). A vertex lies on a grid edge
// (cube edge, face diagonal or main diagonal) where the linear interpolation of tsdf between
// its two voxel centres crosses iso.
//
// Vertices are SHARED: one per crossed grid edge, so a closed surface inside the observed
// region is a closed 2-manifold (every edge in exactly two faces). Positions are world metres,
// taken from voxel centres min_corner_m + voxel_size_m · (i + ½, j + ½, k + ½). Faces are wound
// counter-clockwise seen from the free-space side: the normal (b − a) × (c − a) points towards
// tsdf > iso (out of objects). A cube with an unobserved corner (weight ≤ min_weight) produces
// nothing, so holes in the observation stay holes. Like any linear-interpolation method it
// places surfaces also where tsdf jumps from +μ to a negative value between two observed voxels;
// MeshOptions::skip_truncated drops cubes touching a truncated voxel.

#include <array>
#include <cstdint>
#include <filesystem>
#include <vector>

#include <Eigen/Core>

#include "forcefield/volume_config.h"

namespace forcefield {

struct TriangleMesh {
  std::vector<Eigen::Vector3f> vertices_W;    // world frame, metres
  std::vector<std::array<int32_t, 3>> faces;  // indices into vertices_W, wound as stated above
};

struct MeshOptions {
  double iso_m = 0.0;           // the level extracted, metres (0 = the surface)
  double min_weight = 0.0;      // a voxel counts as observed when its weight > this
  bool skip_truncated = false;  // also skip cubes with a corner at |tsdf| ≥ μ·(1 − 1e-5)
};

/// Marching tetrahedra over `data` (a box of the volume `config`, or all of it; the mesh covers
/// the box). Error{kInvalidArgument} for an invalid config, an inconsistent `data` (sizes, a
/// box outside the volume), a non-finite iso_m or min_weight, or more than 2³¹ − 1 vertices.
TriangleMesh extract_mesh(const VolumeConfig& config, const VolumeData& data, const MeshOptions& options = {});

/// Writes a binary little-endian PLY: "format binary_little_endian 1.0", "element vertex N" with
/// "property float x/y/z" (metres, world frame), "element face M" with
/// "property list uchar int vertex_indices" (always 3). Parent directories are created.
/// Error{kIo} naming the file on failure.
void write_ply(const std::filesystem::path& ply_file, const TriangleMesh& mesh);

/// extract_mesh then write_ply; returns the mesh written.
TriangleMesh write_mesh_ply(const std::filesystem::path& ply_file, const VolumeConfig& config, const VolumeData& data,
                            const MeshOptions& options = {});

}  // namespace forcefield
