#pragma once
// Analytic scenes: a union of convex solids with exact signed distance, its gradient and ray
// intersection, a ray-cast z-depth renderer and camera trajectories. World frame W; camera
// frame C as in forcefield/camera.h (OpenCV: x right, y down, z forward); T_W_C maps camera
// points into the world. SI units throughout.
//
// Solids are plain structs. The free functions below assume a *valid* solid (positive sizes,
// unit axis/normal, orthonormal rotation); run it through normalized() first, or add it to a
// Scene, which does so.

#include <optional>
#include <variant>
#include <vector>

#include <Eigen/Core>

#include "forcefield/camera.h"

namespace forcefield {

/// Box with centre `center_W`, full edge lengths `size_m` along its own axes, and orientation
/// R_W_B (columns = the box axes in the world frame).
struct Box {
  Eigen::Vector3d center_W = Eigen::Vector3d::Zero();
  Eigen::Vector3d size_m = Eigen::Vector3d::Ones();
  Eigen::Matrix3d R_W_B = Eigen::Matrix3d::Identity();
};

struct Sphere {
  Eigen::Vector3d center_W = Eigen::Vector3d::Zero();
  double radius_m = 1.0;
};

/// Finite capped cylinder: the disc of `radius_m` at `base_center_W`, swept `height_m` along
/// `axis_W` (normalised by normalized()).
struct Cylinder {
  Eigen::Vector3d base_center_W = Eigen::Vector3d::Zero();
  Eigen::Vector3d axis_W = Eigen::Vector3d::UnitZ();
  double radius_m = 1.0;
  double height_m = 1.0;
};

/// Half-space. The SOLID lies behind the normal: signed distance = dot(p − point, n̂), positive
/// in front of the plane.
struct Plane {
  Eigen::Vector3d point_W = Eigen::Vector3d::Zero();
  Eigen::Vector3d normal_W = Eigen::Vector3d::UnitZ();
};

/// Capsule: every point within `radius_m` of the segment p0_W–p1_W (a cylinder with
/// hemispherical caps). p0_W == p1_W is allowed and is a sphere.
struct Capsule {
  Eigen::Vector3d p0_W = Eigen::Vector3d::Zero();
  Eigen::Vector3d p1_W = Eigen::Vector3d::UnitZ();
  double radius_m = 1.0;
};

using Solid = std::variant<Box, Sphere, Cylinder, Plane, Capsule>;

/// Returns the solid with its axis/normal normalised. Throws Error{kInvalidArgument} with a
/// message "<field>: <problem>" (e.g. "radius: must be finite and > 0") for non-finite values,
/// sizes/radius/height ≤ 0, a zero axis or normal, or a rotation that is not orthonormal with
/// det +1 within kRotationOrthonormalityTolerance (the box field is called "rotation").
Box normalized(const Box& box);
Sphere normalized(const Sphere& sphere);
Cylinder normalized(const Cylinder& cylinder);
Plane normalized(const Plane& plane);
/// Capsule fields: "p0", "p1" (finite), "radius" (finite and > 0).
Capsule normalized(const Capsule& capsule);
Solid normalized(const Solid& solid);

// Exact Euclidean signed distance in metres: positive outside, negative inside, 0 on the
// surface (for box and capped cylinder exact also near edges, corners and rims, not a bound).
double signed_distance(const Box& box, const Eigen::Vector3d& p_W);
double signed_distance(const Sphere& sphere, const Eigen::Vector3d& p_W);
double signed_distance(const Cylinder& cylinder, const Eigen::Vector3d& p_W);
double signed_distance(const Plane& plane, const Eigen::Vector3d& p_W);
double signed_distance(const Capsule& capsule, const Eigen::Vector3d& p_W);
double signed_distance(const Solid& solid, const Eigen::Vector3d& p_W);

// Unit gradient of the signed distance, all analytic (no finite differences). Where the SDF is
// not differentiable a one-sided choice is returned, documented per solid in scene.cpp (e.g. on
// a box's medial planes inside it: the normal of the first nearest face; at a sphere's centre
// +z).
Eigen::Vector3d sdf_gradient(const Box& box, const Eigen::Vector3d& p_W);
Eigen::Vector3d sdf_gradient(const Sphere& sphere, const Eigen::Vector3d& p_W);
Eigen::Vector3d sdf_gradient(const Cylinder& cylinder, const Eigen::Vector3d& p_W);
Eigen::Vector3d sdf_gradient(const Plane& plane, const Eigen::Vector3d& p_W);
Eigen::Vector3d sdf_gradient(const Capsule& capsule, const Eigen::Vector3d& p_W);
Eigen::Vector3d sdf_gradient(const Solid& solid, const Eigen::Vector3d& p_W);

// Ray intersection: the smallest t ≥ 0 such that origin_W + t·dir_W lies in the (closed) solid,
// nullopt when there is none. dir_W need not be unit and must be non-zero; t is in units of
// |dir_W| (metres for a unit direction). An origin inside the solid gives t = 0. Because every
// solid is convex this is the entry point of the ray, and for a union the minimum over solids
// is exact.
std::optional<double> intersect_ray(const Box& box, const Eigen::Vector3d& origin_W, const Eigen::Vector3d& dir_W);
std::optional<double> intersect_ray(const Sphere& sphere, const Eigen::Vector3d& origin_W,
                                    const Eigen::Vector3d& dir_W);
std::optional<double> intersect_ray(const Cylinder& cylinder, const Eigen::Vector3d& origin_W,
                                    const Eigen::Vector3d& dir_W);
std::optional<double> intersect_ray(const Plane& plane, const Eigen::Vector3d& origin_W, const Eigen::Vector3d& dir_W);
std::optional<double> intersect_ray(const Capsule& capsule, const Eigen::Vector3d& origin_W,
                                    const Eigen::Vector3d& dir_W);
std::optional<double> intersect_ray(const Solid& solid, const Eigen::Vector3d& origin_W, const Eigen::Vector3d& dir_W);

/// Union of solids. The scene distance is the min over the solids' exact SDFs: that is exact
/// outside the union (the nearest surface point belongs to some solid's boundary and is not
/// inside another), but inside overlaps it is only a bound (|d| ≤ the true depth, since the
/// interior boundary faces of overlapping solids are not part of the union's surface).
class Scene {
 public:
  Scene() = default;
  explicit Scene(const std::vector<Solid>& solids);

  /// Validates and normalises (see normalized()), then stores the solid.
  void add(const Solid& solid);
  const std::vector<Solid>& solids() const { return solids_; }
  bool empty() const { return solids_.empty(); }

  /// +infinity for an empty scene.
  double signed_distance(const Eigen::Vector3d& p_W) const;
  /// Gradient of the solid attaining the minimum (the first on ties). Throws
  /// Error{kInvalidArgument} for an empty scene.
  Eigen::Vector3d sdf_gradient(const Eigen::Vector3d& p_W) const;
  /// Smallest t ≥ 0 over all solids (exact for the union, see intersect_ray above).
  std::optional<double> intersect_ray(const Eigen::Vector3d& origin_W, const Eigen::Vector3d& dir_W) const;

 private:
  std::vector<Solid> solids_;
};

/// Ray-casts the scene through every pixel centre (u, v) and returns the z-depth (distance
/// along the optical axis) of the first hit in metres; 0 where nothing is hit or the depth lies
/// outside [min_depth_m, max_depth_m] (inclusive), and 0 for a camera inside a solid. Throws
/// Error{kInvalidIntrinsics}/{kInvalidPose} via validate()/validate_pose(), and
/// Error{kInvalidArgument} unless 0 ≤ min_depth_m < max_depth_m, both finite. Runs on up to
/// std::thread::hardware_concurrency() threads (at most 8) over row blocks; the result does not
/// depend on the thread count.
DepthImage render_depth(const Scene& scene, const Intrinsics& K, const Eigen::Matrix4d& T_W_C, double min_depth_m,
                        double max_depth_m);

/// Camera pose at eye_W looking at target_W: camera z points at the target, camera x =
/// normalise(z × up_W) (to the right in the image), camera y = z × x (≈ −up_W, image down).
/// Throws Error{kInvalidArgument} for non-finite input, eye == target, or up parallel to the
/// viewing direction.
Eigen::Matrix4d look_at_T_W_C(const Eigen::Vector3d& eye_W, const Eigen::Vector3d& target_W,
                              const Eigen::Vector3d& up_W);

/// `frames` poses on the horizontal circle (world z up) of radius radius_m around center_W at
/// height center_W.z + height_m, at angles start_deg … end_deg inclusive, evenly spaced
/// (angle 0 = +x, counter-clockwise about +z seen from above), each looking at center_W with
/// up = +z. frames == 1 gives the start pose. Throws Error{kInvalidArgument} for frames < 1,
/// radius_m ≤ 0 or non-finite input.
std::vector<Eigen::Matrix4d> orbit_trajectory(const Eigen::Vector3d& center_W, double radius_m, double height_m,
                                              double start_deg, double end_deg, int frames);

}  // namespace forcefield
