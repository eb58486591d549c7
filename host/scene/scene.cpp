#include "scene/scene.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>
#include <string>

#include "forcefield/error.h"
#include "forcefield/parallel_for.h"

namespace forcefield {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

[[noreturn]] void fail(const std::string& message) { throw Error(ErrorCode::kInvalidArgument, message); }

void require_finite(const Eigen::Vector3d& v, const char* field) {
  if (!v.allFinite()) fail(std::string(field) + ": must be finite");
}
void require_positive(double x, const char* field) {
  if (!std::isfinite(x) || x <= 0) fail(std::string(field) + ": must be finite and > 0");
}
Eigen::Vector3d unit(const Eigen::Vector3d& v, const char* field) {
  require_finite(v, field);
  const double n = v.norm();
  if (!(n > 1e-12)) fail(std::string(field) + ": must be non-zero");
  return v / n;
}

double sign_or_plus(double x) { return x < 0 ? -1.0 : 1.0; }

// --- Ray intervals. Every solid is convex, so a ray meets it in one interval [t0, t1]. ---
struct Interval {
  double t0 = -kInf, t1 = kInf;
  bool empty() const { return !(t0 <= t1); }
  void clip(double a, double b) {
    t0 = std::max(t0, a);
    t1 = std::min(t1, b);
  }
};

// Restricts `iv` to the t where lo ≤ x0 + t·dx ≤ hi.
void clip_slab(Interval& iv, double x0, double dx, double lo, double hi) {
  if (dx == 0) {
    if (x0 < lo || x0 > hi) iv.clip(kInf, -kInf);  // never inside the slab
    return;
  }
  const double ta = (lo - x0) / dx, tb = (hi - x0) / dx;
  iv.clip(std::min(ta, tb), std::max(ta, tb));
}

// Restricts `iv` to the t where a·t² + 2·b·t + c ≤ 0 with a ≥ 0 (a point within a radius).
void clip_quadratic(Interval& iv, double a, double b, double c) {
  if (a == 0) {  // the distance does not change along the ray (b is then 0 as well)
    if (c > 0) iv.clip(kInf, -kInf);
    return;
  }
  const double disc = b * b - a * c;
  if (disc < 0) {
    iv.clip(kInf, -kInf);
    return;
  }
  const double s = std::sqrt(disc);
  iv.clip((-b - s) / a, (-b + s) / a);
}

std::optional<double> entry(const Interval& iv) {
  const double t = std::max(iv.t0, 0.0);
  if (iv.empty() || iv.t1 < t) return std::nullopt;
  return t;
}

// Capped-cylinder local coordinates of p: radial offset from the axis and height above the
// mid-plane.
struct CylinderCoords {
  Eigen::Vector3d radial;
  double rho, h_mid;
};
CylinderCoords cylinder_coords(const Cylinder& c, const Eigen::Vector3d& p_W) {
  const Eigen::Vector3d v = p_W - c.base_center_W;
  const double along = v.dot(c.axis_W);
  const Eigen::Vector3d radial = v - along * c.axis_W;
  return {radial, radial.norm(), along - 0.5 * c.height_m};
}

}  // namespace

// ------------------------------------------------------------------------------------------
// Validation
Box normalized(const Box& box) {
  require_finite(box.center_W, "center");
  require_finite(box.size_m, "size");
  for (int i = 0; i < 3; ++i) require_positive(box.size_m[i], "size");
  const Eigen::Matrix3d& R = box.R_W_B;
  if (!R.allFinite() ||
      (R.transpose() * R - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff() > kRotationOrthonormalityTolerance ||
      std::abs(R.determinant() - 1.0) > kRotationOrthonormalityTolerance) {
    fail("rotation: must be orthonormal with det +1");
  }
  return box;
}

Sphere normalized(const Sphere& sphere) {
  require_finite(sphere.center_W, "center");
  require_positive(sphere.radius_m, "radius");
  return sphere;
}

Cylinder normalized(const Cylinder& cylinder) {
  Cylinder c = cylinder;
  require_finite(c.base_center_W, "base_center");
  c.axis_W = unit(c.axis_W, "axis");
  require_positive(c.radius_m, "radius");
  require_positive(c.height_m, "height");
  return c;
}

Plane normalized(const Plane& plane) {
  Plane p = plane;
  require_finite(p.point_W, "point");
  p.normal_W = unit(p.normal_W, "normal");
  return p;
}

Capsule normalized(const Capsule& capsule) {
  require_finite(capsule.p0_W, "p0");
  require_finite(capsule.p1_W, "p1");
  require_positive(capsule.radius_m, "radius");
  return capsule;
}

Solid normalized(const Solid& solid) {
  return std::visit([](const auto& s) -> Solid { return normalized(s); }, solid);
}

// ------------------------------------------------------------------------------------------
// Box: p_B = R_W_Bᵀ (p − c), q = |p_B| − half. Outside, the distance is |max(q, 0)| (to a face,
// edge or corner); inside, it is max(q) (the nearest face).
double signed_distance(const Box& box, const Eigen::Vector3d& p_W) {
  const Eigen::Vector3d p_B = box.R_W_B.transpose() * (p_W - box.center_W);
  const Eigen::Vector3d q = p_B.cwiseAbs() - 0.5 * box.size_m;
  return q.cwiseMax(0.0).norm() + std::min(q.maxCoeff(), 0.0);
}

// Outside: (p − nearest surface point)/distance. Inside and on the surface: the normal of the
// nearest face; on ties (medial planes, box centre) the first such axis, positive side at 0.
Eigen::Vector3d sdf_gradient(const Box& box, const Eigen::Vector3d& p_W) {
  const Eigen::Vector3d p_B = box.R_W_B.transpose() * (p_W - box.center_W);
  const Eigen::Vector3d q = p_B.cwiseAbs() - 0.5 * box.size_m;
  Eigen::Vector3d g_B = Eigen::Vector3d::Zero();
  const Eigen::Vector3d outside = q.cwiseMax(0.0);
  const double n = outside.norm();
  if (n > 0) {
    for (int i = 0; i < 3; ++i) g_B[i] = sign_or_plus(p_B[i]) * outside[i] / n;
  } else {
    Eigen::Index k = 0;
    q.maxCoeff(&k);
    g_B[k] = sign_or_plus(p_B[k]);
  }
  return box.R_W_B * g_B;
}

std::optional<double> intersect_ray(const Box& box, const Eigen::Vector3d& origin_W, const Eigen::Vector3d& dir_W) {
  const Eigen::Vector3d o_B = box.R_W_B.transpose() * (origin_W - box.center_W);
  const Eigen::Vector3d d_B = box.R_W_B.transpose() * dir_W;
  Interval iv;
  for (int i = 0; i < 3; ++i) {
    const double h = 0.5 * box.size_m[i];
    clip_slab(iv, o_B[i], d_B[i], -h, h);
  }
  return entry(iv);
}

// ------------------------------------------------------------------------------------------
// Sphere. At the centre the gradient is undefined; +z is returned.
double signed_distance(const Sphere& sphere, const Eigen::Vector3d& p_W) {
  return (p_W - sphere.center_W).norm() - sphere.radius_m;
}

Eigen::Vector3d sdf_gradient(const Sphere& sphere, const Eigen::Vector3d& p_W) {
  const Eigen::Vector3d v = p_W - sphere.center_W;
  const double n = v.norm();
  return n > 0 ? Eigen::Vector3d(v / n) : Eigen::Vector3d::UnitZ();
}

std::optional<double> intersect_ray(const Sphere& sphere, const Eigen::Vector3d& origin_W,
                                    const Eigen::Vector3d& dir_W) {
  const Eigen::Vector3d oc = origin_W - sphere.center_W;
  Interval iv;
  clip_quadratic(iv, dir_W.squaredNorm(), dir_W.dot(oc), oc.squaredNorm() - sphere.radius_m * sphere.radius_m);
  return entry(iv);
}

// ------------------------------------------------------------------------------------------
// Capped cylinder: the 2-D box SDF in (rho, h_mid) with q = (rho − r, |h_mid| − height/2):
// outside the distance is to the mantle, a cap or the rim circle; inside to the nearest of them.
double signed_distance(const Cylinder& cylinder, const Eigen::Vector3d& p_W) {
  const CylinderCoords c = cylinder_coords(cylinder, p_W);
  const double q0 = c.rho - cylinder.radius_m;
  const double q1 = std::abs(c.h_mid) - 0.5 * cylinder.height_m;
  return std::hypot(std::max(q0, 0.0), std::max(q1, 0.0)) + std::min(std::max(q0, q1), 0.0);
}

// Outside: (p − nearest surface point)/distance. Inside: the mantle's radial direction if the
// mantle is at least as near as a cap, else the cap normal. On the axis the radial direction is
// undefined and an arbitrary unit vector perpendicular to the axis is used; at the mid-plane the
// +axis cap is taken.
Eigen::Vector3d sdf_gradient(const Cylinder& cylinder, const Eigen::Vector3d& p_W) {
  const CylinderCoords c = cylinder_coords(cylinder, p_W);
  const double q0 = c.rho - cylinder.radius_m;
  const double q1 = std::abs(c.h_mid) - 0.5 * cylinder.height_m;
  const Eigen::Vector3d e_radial =
      c.rho > 0 ? Eigen::Vector3d(c.radial / c.rho) : Eigen::Vector3d(cylinder.axis_W.unitOrthogonal());
  const Eigen::Vector3d e_axial = sign_or_plus(c.h_mid) * cylinder.axis_W;
  const double a = std::max(q0, 0.0), b = std::max(q1, 0.0);
  if (a > 0 || b > 0) return (a * e_radial + b * e_axial) / std::hypot(a, b);
  return q0 >= q1 ? e_radial : e_axial;
}

std::optional<double> intersect_ray(const Cylinder& cylinder, const Eigen::Vector3d& origin_W,
                                    const Eigen::Vector3d& dir_W) {
  const Eigen::Vector3d& a = cylinder.axis_W;
  const Eigen::Vector3d v = origin_W - cylinder.base_center_W;
  const double o_a = v.dot(a), d_a = dir_W.dot(a);
  const Eigen::Vector3d o_r = v - o_a * a, d_r = dir_W - d_a * a;
  Interval iv;
  clip_slab(iv, o_a, d_a, 0.0, cylinder.height_m);
  clip_quadratic(iv, d_r.squaredNorm(), d_r.dot(o_r), o_r.squaredNorm() - cylinder.radius_m * cylinder.radius_m);
  return entry(iv);
}

// ------------------------------------------------------------------------------------------
// Plane (half-space behind the normal).
double signed_distance(const Plane& plane, const Eigen::Vector3d& p_W) {
  return (p_W - plane.point_W).dot(plane.normal_W);
}

Eigen::Vector3d sdf_gradient(const Plane& plane, const Eigen::Vector3d&) { return plane.normal_W; }

std::optional<double> intersect_ray(const Plane& plane, const Eigen::Vector3d& origin_W, const Eigen::Vector3d& dir_W) {
  Interval iv;
  // s(t) = s0 + t·ds ≤ 0 is a slab with only an upper bound.
  clip_slab(iv, signed_distance(plane, origin_W), dir_W.dot(plane.normal_W), -kInf, 0.0);
  return entry(iv);
}

// ------------------------------------------------------------------------------------------
// Capsule: the distance to the segment minus the radius. The closest segment point is
// p0 + t·(p1 − p0) with t = clamp((p − p0)·(p1 − p0) / |p1 − p0|², 0, 1) (t = 0 for p0 == p1).
namespace {
Eigen::Vector3d capsule_closest_point(const Capsule& capsule, const Eigen::Vector3d& p_W) {
  const Eigen::Vector3d axis = capsule.p1_W - capsule.p0_W;
  const double length2 = axis.squaredNorm();
  const double t = length2 > 0 ? std::clamp((p_W - capsule.p0_W).dot(axis) / length2, 0.0, 1.0) : 0.0;
  return capsule.p0_W + t * axis;
}
}  // namespace

double signed_distance(const Capsule& capsule, const Eigen::Vector3d& p_W) {
  return (p_W - capsule_closest_point(capsule, p_W)).norm() - capsule.radius_m;
}

// (p − closest segment point)/distance off the segment. On it (within 1e-12 m, where rounding
// of the closest point leaves only noise) the gradient is undefined: a unit vector perpendicular
// to the axis is returned (+z for p0 == p1).
Eigen::Vector3d sdf_gradient(const Capsule& capsule, const Eigen::Vector3d& p_W) {
  const Eigen::Vector3d v = p_W - capsule_closest_point(capsule, p_W);
  const double n = v.norm();
  if (n > 1e-12) return v / n;
  const Eigen::Vector3d axis = capsule.p1_W - capsule.p0_W;
  return axis.norm() > 0 ? Eigen::Vector3d(axis.unitOrthogonal()) : Eigen::Vector3d::UnitZ();
}

// The capsule is the union of its two end balls and the cylinder between them, each convex; the
// ray's first point in the union is the smallest of the first points in each part.
std::optional<double> intersect_ray(const Capsule& capsule, const Eigen::Vector3d& origin_W,
                                    const Eigen::Vector3d& dir_W) {
  const double r2 = capsule.radius_m * capsule.radius_m;
  std::optional<double> best;
  const auto keep = [&](const std::optional<double>& t) {
    if (t && (!best || *t < *best)) best = t;
  };
  for (const Eigen::Vector3d* end : {&capsule.p0_W, &capsule.p1_W}) {
    const Eigen::Vector3d oc = origin_W - *end;
    Interval iv;
    clip_quadratic(iv, dir_W.squaredNorm(), dir_W.dot(oc), oc.squaredNorm() - r2);
    keep(entry(iv));
  }
  const Eigen::Vector3d axis = capsule.p1_W - capsule.p0_W;
  const double length = axis.norm();
  if (length > 0) {
    const Eigen::Vector3d a = axis / length;
    const Eigen::Vector3d v = origin_W - capsule.p0_W;
    const double o_a = v.dot(a), d_a = dir_W.dot(a);
    const Eigen::Vector3d o_r = v - o_a * a, d_r = dir_W - d_a * a;
    Interval iv;
    clip_slab(iv, o_a, d_a, 0.0, length);
    clip_quadratic(iv, d_r.squaredNorm(), d_r.dot(o_r), o_r.squaredNorm() - r2);
    keep(entry(iv));
  }
  return best;
}

// ------------------------------------------------------------------------------------------
// Variant dispatch and the union.
double signed_distance(const Solid& solid, const Eigen::Vector3d& p_W) {
  return std::visit([&](const auto& s) { return signed_distance(s, p_W); }, solid);
}
Eigen::Vector3d sdf_gradient(const Solid& solid, const Eigen::Vector3d& p_W) {
  return std::visit([&](const auto& s) { return sdf_gradient(s, p_W); }, solid);
}
std::optional<double> intersect_ray(const Solid& solid, const Eigen::Vector3d& origin_W, const Eigen::Vector3d& dir_W) {
  return std::visit([&](const auto& s) { return intersect_ray(s, origin_W, dir_W); }, solid);
}

Scene::Scene(const std::vector<Solid>& solids) {
  for (const Solid& s : solids) add(s);
}

void Scene::add(const Solid& solid) { solids_.push_back(normalized(solid)); }

double Scene::signed_distance(const Eigen::Vector3d& p_W) const {
  double d = kInf;
  for (const Solid& s : solids_) d = std::min(d, forcefield::signed_distance(s, p_W));
  return d;
}

Eigen::Vector3d Scene::sdf_gradient(const Eigen::Vector3d& p_W) const {
  if (solids_.empty()) fail("sdf_gradient of an empty scene");
  size_t best = 0;
  double d_best = kInf;
  for (size_t i = 0; i < solids_.size(); ++i) {
    const double d = forcefield::signed_distance(solids_[i], p_W);
    if (d < d_best) d_best = d, best = i;
  }
  return forcefield::sdf_gradient(solids_[best], p_W);
}

std::optional<double> Scene::intersect_ray(const Eigen::Vector3d& origin_W, const Eigen::Vector3d& dir_W) const {
  std::optional<double> best;
  for (const Solid& s : solids_) {
    const std::optional<double> t = forcefield::intersect_ray(s, origin_W, dir_W);
    if (t && (!best || *t < *best)) best = t;
  }
  return best;
}

// ------------------------------------------------------------------------------------------
// Rendering. The ray through pixel (u, v) has camera direction ((u − cx)/fx, (v − cy)/fy, 1);
// with that (non-unit) direction the ray parameter t *is* the z-depth.
DepthImage render_depth(const Scene& scene, const Intrinsics& K, const Eigen::Matrix4d& T_W_C, double min_depth_m,
                        double max_depth_m) {
  validate(K);
  validate_pose(T_W_C);
  if (!std::isfinite(min_depth_m) || !std::isfinite(max_depth_m) || min_depth_m < 0 || min_depth_m >= max_depth_m) {
    fail("render_depth: need finite 0 <= min_depth_m < max_depth_m");
  }
  DepthImage image;
  image.width = K.width;
  image.height = K.height;
  image.depth_m.assign(static_cast<size_t>(K.width) * static_cast<size_t>(K.height), 0.0f);

  const Eigen::Matrix3d R = T_W_C.topLeftCorner<3, 3>();
  const Eigen::Vector3d origin_W = T_W_C.topRightCorner<3, 1>();
  auto render_rows = [&](int v0, int v1) {
    for (int v = v0; v < v1; ++v) {
      for (int u = 0; u < K.width; ++u) {
        const Eigen::Vector3d ray_C = unproject(K, u, v, 1.0);  // the ray through pixel (u, v), z = 1
        const Eigen::Vector3d dir_W = R.col(0) * ray_C.x() + R.col(1) * ray_C.y() + R.col(2);
        const std::optional<double> t = scene.intersect_ray(origin_W, dir_W);
        if (t && *t > 0 && *t >= min_depth_m && *t <= max_depth_m) {
          image.depth_m[static_cast<size_t>(v) * K.width + u] = static_cast<float>(*t);
        }
      }
    }
  };

  // Each pixel is written by one row's loop alone, so the image does not depend on the split.
  parallel_for_chunks(0, K.height, parallel_threads(8), [&](int64_t v_begin, int64_t v_end, int) {
    render_rows(static_cast<int>(v_begin), static_cast<int>(v_end));
  });
  return image;
}

// ------------------------------------------------------------------------------------------
// Trajectories.
Eigen::Matrix4d look_at_T_W_C(const Eigen::Vector3d& eye_W, const Eigen::Vector3d& target_W,
                              const Eigen::Vector3d& up_W) {
  if (!eye_W.allFinite() || !target_W.allFinite() || !up_W.allFinite()) {
    fail("look_at_T_W_C: eye, target and up must be finite");
  }
  const Eigen::Vector3d forward = target_W - eye_W;
  if (!(forward.norm() > 1e-12)) fail("look_at_T_W_C: eye and target coincide");
  const Eigen::Vector3d z = forward.normalized();
  const Eigen::Vector3d x_unnormalised = z.cross(up_W);
  if (!(x_unnormalised.norm() > 1e-9 * std::max(up_W.norm(), 1e-300))) {
    fail("look_at_T_W_C: up is zero or parallel to the viewing direction");
  }
  const Eigen::Vector3d x = x_unnormalised.normalized();
  const Eigen::Vector3d y = z.cross(x);
  Eigen::Matrix4d T = Eigen::Matrix4d::Identity();
  T.block<3, 1>(0, 0) = x;
  T.block<3, 1>(0, 1) = y;
  T.block<3, 1>(0, 2) = z;
  T.block<3, 1>(0, 3) = eye_W;
  return T;
}

std::vector<Eigen::Matrix4d> orbit_trajectory(const Eigen::Vector3d& center_W, double radius_m, double height_m,
                                              double start_deg, double end_deg, int frames) {
  if (frames < 1) fail("orbit_trajectory: frames must be >= 1");
  if (!center_W.allFinite() || !std::isfinite(height_m) || !std::isfinite(start_deg) || !std::isfinite(end_deg)) {
    fail("orbit_trajectory: centre, height and angles must be finite");
  }
  require_positive(radius_m, "orbit_trajectory: radius_m");
  std::vector<Eigen::Matrix4d> poses;
  poses.reserve(static_cast<size_t>(frames));
  for (int i = 0; i < frames; ++i) {
    const double s = frames == 1 ? 0.0 : double(i) / double(frames - 1);
    const double theta = (start_deg + (end_deg - start_deg) * s) * std::numbers::pi / 180.0;
    const Eigen::Vector3d eye =
        center_W + Eigen::Vector3d(radius_m * std::cos(theta), radius_m * std::sin(theta), height_m);
    poses.push_back(look_at_T_W_C(eye, center_W, Eigen::Vector3d::UnitZ()));
  }
  return poses;
}

}  // namespace forcefield
