// The Python extension module forcefield._forcefield (re-exported by the package `forcefield`):
// the engine's devices, Engine, Volume (integrate, read back, forces, wrench, mesh, save/load),
// the scene renderer with the D435 noise model and the TUM dataset reader. docs/python.md is its
// guide; python/module/forcefield/_forcefield.pyi its typed signature; frames and units as in the
// C++ headers (W = world, C = camera, R = the wrench's reference frame; metres, 1/m forces).
#include <cmath>
#include <cstring>
#include <filesystem>
#include <memory>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>
#include <pybind11/stl/filesystem.h>

#include "arrays.h"
#include "dataset/tum_dataset.h"
#include "errors.h"
#include "forcefield/camera.h"
#include "forcefield/engine.h"
#include "forcefield/error.h"
#include "forcefield/force.h"
#include "forcefield/volume_config.h"
#include "scene/d435_noise.h"
#include "scene/scene.h"
#include "scene/scene_json.h"
#include "volume.h"

namespace py = pybind11;
using namespace pybind11::literals;

namespace forcefield::python {

/// One row of Volume.forces(): the columns of `forcefield query`, plus observed_count. status is
/// the force_status bit set (forcefield.status_names() spells it as query's CSV does).
struct ForceRow {
  double x, y, z;     // the control point, world frame, m
  double fx, fy, fz;  // F of eq. 6, world axes, 1/m
  double d;           // distance at the point after the fill, m
  double gx, gy, gz;  // ∇C of eq. 7, world axes, m/m
  double observed_fraction;
  uint32_t filled;
  uint32_t status;
  uint32_t observed_count;
};

}  // namespace forcefield::python

namespace forcefield::python {
namespace {

// ---------------------------------------------------------------------------------------------
// Arrays that own a vector's memory: numpy shares it, no copy.

template <typename T>
py::array_t<T> owning_array(std::vector<T>&& values, std::vector<py::ssize_t> shape) {
  auto* holder = new std::vector<T>(std::move(values));
  py::capsule owner(holder, [](void* p) { delete static_cast<std::vector<T>*>(p); });
  return py::array_t<T>(shape, holder->data(), owner);
}

py::array_t<double> vector3_array(const Eigen::Vector3d& v) {
  py::array_t<double> out(3);
  for (int i = 0; i < 3; ++i) out.mutable_at(i) = v(i);
  return out;
}

py::array_t<double> k_matrix(const Intrinsics& K) {
  py::array_t<double> out({3, 3});
  auto v = out.mutable_unchecked<2>();
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) v(r, c) = 0.0;
  }
  v(0, 0) = K.fx;
  v(1, 1) = K.fy;
  v(0, 2) = K.cx;
  v(1, 2) = K.cy;
  v(2, 2) = 1.0;
  return out;
}

// ---------------------------------------------------------------------------------------------
// Arguments.

/// K as a 3×3 pinhole matrix [[fx, 0, cx], [0, fy, cy], [0, 0, 1]] or (fx, fy, cx, cy), pixels.
Intrinsics parse_intrinsics(const py::handle& obj, int width, int height) {
  const std::string expected =
      "a 3x3 pinhole matrix [[fx, 0, cx], [0, fy, cy], [0, 0, 1]] or (fx, fy, cx, cy) in pixels";
  const py::array_t<double> a = as_real_array(obj, "K", expected);
  Intrinsics K;
  if (a.ndim() == 1 && a.shape(0) == 4) {
    K = pinhole(a.at(0), a.at(1), a.at(2), a.at(3), width, height);
  } else if (a.ndim() == 2 && a.shape(0) == 3 && a.shape(1) == 3) {
    const Eigen::Matrix3d m = as_matrix<3, 3>(a, "K", expected);
    if (m(0, 1) != 0.0 || m(1, 0) != 0.0 || m(2, 0) != 0.0 || m(2, 1) != 0.0 || m(2, 2) != 1.0) {
      invalid("K", "expected [[fx, 0, cx], [0, fy, cy], [0, 0, 1]] (no skew, last row 0 0 1)");
    }
    K = pinhole(m(0, 0), m(1, 1), m(0, 2), m(1, 2), width, height);
  } else {
    invalid("K", "expected " + expected + ", got shape " + shape_text(a));
  }
  try {
    validate(K);
  } catch (const Error& e) {
    invalid("K", e.what());
  }
  return K;
}

Eigen::Matrix4d parse_pose(const py::handle& obj, const std::string& param, const std::string& meaning) {
  const Eigen::Matrix4d T = as_matrix<4, 4>(obj, param, "a 4x4 rigid transform (" + meaning + ", metres)");
  try {
    validate_pose(T);
  } catch (const Error& e) {
    throw Error(ErrorCode::kInvalidPose, param + ": " + e.what());
  }
  return T;
}

/// Control points: an (N, 3) array of x, y, z (world frame, metres), 1 ≤ N ≤ kMaxControlPoints.
std::vector<Eigen::Vector3d> parse_points(const py::handle& obj) {
  const std::string expected = "an (N, 3) array of control points x, y, z (world frame, metres)";
  const py::array_t<double> a = as_real_array(obj, "points", expected);
  if (a.ndim() != 2 || a.shape(1) != 3) invalid("points", "expected " + expected + ", got shape " + shape_text(a));
  const auto n = static_cast<size_t>(a.shape(0));
  if (n == 0 || n > kMaxControlPoints) {
    invalid("points", "expected 1 to " + std::to_string(kMaxControlPoints) + " points (kMaxControlPoints), got " +
                          std::to_string(n));
  }
  std::vector<Eigen::Vector3d> points(n);
  auto v = a.unchecked<2>();
  for (size_t i = 0; i < n; ++i) {
    points[i] = {v(static_cast<py::ssize_t>(i), 0), v(static_cast<py::ssize_t>(i), 1),
                 v(static_cast<py::ssize_t>(i), 2)};
    if (!points[i].allFinite()) invalid("points", "row " + std::to_string(i) + " is not finite");
  }
  return points;
}

/// The force options of `forcefield query`, with its names and defaults; validated here so that
/// each error names the Python parameter.
ForceParams parse_force_params(int n, int step, std::optional<double> sigma, double min_observed, double f_max,
                               const std::string& clamp, const std::string& distance, const std::string& fill,
                               bool truncated_unobserved, const std::string& inside = "push-out",
                               const std::string& wrench_mean = "contributing") {
  ForceParams p;
  if (n < 3 || n > kMaxNeighbourhoodSize || n % 2 == 0) {
    invalid("n", "must be odd and in [3, " + std::to_string(kMaxNeighbourhoodSize) + "], got " + std::to_string(n));
  }
  if (step < 1) invalid("step", "must be >= 1, got " + std::to_string(step));
  p.n = n;
  p.step = step;
  p.sigma_samples = sigma.value_or(default_sigma_samples(n));
  if (!std::isfinite(p.sigma_samples) || p.sigma_samples <= 0) invalid("sigma", "must be finite and > 0 (samples)");
  if (!std::isfinite(min_observed) || min_observed <= 0 || min_observed > 1) {
    invalid("min_observed", "must be in (0, 1], got " + std::to_string(min_observed));
  }
  p.min_observed_fraction = min_observed;
  if (!std::isfinite(f_max) || f_max <= 0) invalid("f_max", "must be finite and > 0 (1/m)");
  p.f_max = f_max;
  try {
    p.clamp = parse_force_clamp(clamp);
  } catch (const Error&) {
    invalid("clamp", "expected 'tanh' or 'hard', got '" + clamp + "'");
  }
  try {
    p.distance = parse_distance_sampling(distance);
  } catch (const Error&) {
    invalid("distance", "expected 'trilinear' or 'nearest', got '" + distance + "'");
  }
  try {
    p.fill = parse_fill_rule(fill);
  } catch (const Error&) {
    invalid("fill", "expected 'plane', 'nearest' or 'arrival', got '" + fill + "'");
  }
  p.truncated_as_unobserved = truncated_unobserved;
  try {
    p.inside = parse_inside_force(inside);
  } catch (const Error&) {
    invalid("inside", "expected 'push-out' or 'as-printed', got '" + inside + "'");
  }
  try {
    p.wrench_mean = parse_wrench_mean(wrench_mean);
  } catch (const Error&) {
    invalid("wrench_mean", "expected 'contributing' or 'all', got '" + wrench_mean + "'");
  }
  validate(p);
  return p;
}

ForceBackend parse_backend(const std::string& name) {
  if (name == "auto") return ForceBackend::kAuto;
  if (name == "device") return ForceBackend::kDevice;
  if (name == "host") return ForceBackend::kHost;
  invalid("backend", "expected 'auto', 'device' or 'host', got '" + name + "'");
}

VolumeConfig parse_volume_config(const py::handle& dims, double voxel_size_m, const py::handle& min_corner_m,
                                 double truncation_m, const std::string& merge, double exp_n, double max_weight,
                                 const std::string& storage, const std::string& exp_weight = "magnitude",
                                 bool first_weight_one = false) {
  VolumeConfig c;
  c.dims = as_index3(dims, "dims", true, 1);
  if (!std::isfinite(voxel_size_m) || voxel_size_m <= 0) invalid("voxel_size_m", "must be finite and > 0 (metres)");
  c.voxel_size_m = voxel_size_m;
  c.min_corner_m = as_vector<3>(min_corner_m, "min_corner_m", "3 numbers (world frame, metres)");
  if (!std::isfinite(truncation_m) || truncation_m <= 0) invalid("truncation_m", "must be finite and > 0 (metres)");
  if (truncation_m < voxel_size_m) {
    invalid("truncation_m",
            "must be at least one voxel (" + std::to_string(voxel_size_m) + " m), got " + std::to_string(truncation_m));
  }
  c.truncation_distance_m = truncation_m;
  try {
    c.merge = parse_merge_scheme(merge);
  } catch (const Error&) {
    invalid("merge", "expected 'average', 'minimum' or 'exp', got '" + merge + "'");
  }
  if (!std::isfinite(exp_n) || exp_n <= 0) invalid("exp_n", "must be finite and > 0");
  c.exp_n = exp_n;
  if (!std::isfinite(max_weight) || max_weight < 0) invalid("max_weight", "must be finite and >= 0 (0 = no cap)");
  c.max_weight = max_weight;
  try {
    c.exp_weight = parse_exp_weight_reading(exp_weight);
  } catch (const Error&) {
    invalid("exp_weight", "expected 'magnitude' or 'as-printed', got '" + exp_weight + "'");
  }
  c.first_weight_one = first_weight_one;
  try {
    c.storage = parse_voxel_storage(storage);
  } catch (const Error&) {
    invalid("storage", "expected 'float32' or 'compact16', got '" + storage + "'");
  }
  validate(c);
  return c;
}

/// The depth image of integrate(): (H, W) float32 metres (NaN/0 invalid) or uint16 raw with
/// depth_scale (raw units per metre). Converted with the GIL released.
DepthImage parse_depth(const py::handle& obj, std::optional<double> depth_scale) {
  const std::string expected =
      "an (H, W) depth image: float32 metres (NaN or 0 = invalid) or uint16 raw with depth_scale";
  py::array a = require_array(obj, "depth", expected, {py::dtype::of<float>(), py::dtype::of<uint16_t>()}, 2);
  const auto height = a.shape(0), width = a.shape(1);
  if (width <= 0 || height <= 0) invalid("depth", "expected " + expected + ", got shape " + shape_text(a));
  if (width > (1 << 20) || height > (1 << 20)) invalid("depth", "image of " + shape_text(a) + " pixels is too large");
  const bool raw = a.dtype().equal(py::dtype::of<uint16_t>());
  if (raw && !depth_scale) invalid("depth_scale", "required for uint16 depth (raw units per metre, e.g. 1000 for mm)");
  if (!raw && depth_scale) {
    invalid("depth_scale", "only for uint16 depth: float32 depth is already in metres (leave depth_scale out)");
  }
  if (raw && (!std::isfinite(*depth_scale) || *depth_scale <= 0)) {
    invalid("depth_scale", "must be finite and > 0 (raw units per metre)");
  }
  const auto pixels = static_cast<size_t>(width) * static_cast<size_t>(height);
  py::gil_scoped_release release;
  if (raw) {
    return depth_from_u16(std::span<const uint16_t>(static_cast<const uint16_t*>(a.data()), pixels),
                          static_cast<int>(width), static_cast<int>(height), *depth_scale);
  }
  DepthImage depth;
  depth.width = static_cast<int>(width);
  depth.height = static_cast<int>(height);
  const auto* values = static_cast<const float*>(a.data());
  depth.depth_m.assign(values, values + pixels);
  return depth;
}

py::array_t<ForceRow> force_rows(std::span<const Eigen::Vector3d> points, std::span<const ForceResult> results) {
  py::array_t<ForceRow> out(static_cast<py::ssize_t>(results.size()));
  auto rows = out.mutable_unchecked<1>();
  for (size_t i = 0; i < results.size(); ++i) {
    const ForceResult& r = results[i];
    ForceRow& row = rows(static_cast<py::ssize_t>(i));
    row = ForceRow{points[i].x(),       points[i].y(), points[i].z(),    r.force_W.x(),    r.force_W.y(),
                   r.force_W.z(),       r.distance_m,  r.gradient_W.x(), r.gradient_W.y(), r.gradient_W.z(),
                   r.observed_fraction, r.filled,      r.status,         r.observed_count};
  }
  return out;
}

py::dict config_dict(const VolumeConfig& c) {
  return py::dict("dims"_a = py::make_tuple(c.dims[0], c.dims[1], c.dims[2]), "voxel_size_m"_a = c.voxel_size_m,
                  "min_corner_m"_a = py::make_tuple(c.min_corner_m.x(), c.min_corner_m.y(), c.min_corner_m.z()),
                  "truncation_m"_a = c.truncation_distance_m, "merge"_a = to_string(c.merge), "exp_n"_a = c.exp_n,
                  "max_weight"_a = c.max_weight, "storage"_a = to_string(c.storage),
                  "exp_weight"_a = to_string(c.exp_weight), "first_weight_one"_a = c.first_weight_one);
}

py::dict map_state_dict(const MapState& s) {
  return py::dict("frames"_a = s.frames, "frame_id"_a = s.newest.id, "stamp_ns"_a = s.newest.stamp_ns,
                  "camera_id"_a = s.newest.camera_id, "generation"_a = s.generation);
}

py::dict device_dict(const DeviceInfo& d) {
  const DeviceLimits& l = d.limits;
  py::dict limits(
      "max_storage_buffer_range"_a = l.max_storage_buffer_range,
      "max_memory_allocation_size"_a = l.max_memory_allocation_size, "max_buffer_size"_a = l.max_buffer_size,
      "device_local_heap_bytes"_a = l.device_local_heap_bytes, "max_push_constants_size"_a = l.max_push_constants_size,
      "max_compute_workgroup_invocations"_a = l.max_compute_workgroup_invocations,
      "max_per_stage_storage_buffers"_a = l.max_per_stage_storage_buffers, "subgroup_size"_a = l.subgroup_size,
      "min_storage_buffer_offset_alignment"_a = l.min_storage_buffer_offset_alignment,
      "max_texel_buffer_elements"_a = l.max_texel_buffer_elements, "timestamps"_a = l.timestamps,
      "timestamp_period_ns"_a = l.timestamp_period_ns);
  return py::dict("index"_a = d.index, "name"_a = d.name, "type"_a = to_string(d.type), "driver"_a = d.driver_name,
                  "driver_info"_a = d.driver_info, "api_version"_a = d.api_version, "limits"_a = limits,
                  "shader_int64"_a = d.shader_int64, "second_compute_queue"_a = d.second_compute_queue,
                  "suitable"_a = d.suitable, "rejection"_a = d.rejection);
}

/// The tsdf and weight of a read box as (nx, ny, nz) float32 arrays sharing the read's memory.
py::tuple volume_arrays(VolumeData&& data) {
  const std::vector<py::ssize_t> shape{data.dims[0], data.dims[1], data.dims[2]};
  auto tsdf = owning_array(std::move(data.tsdf_m), shape);
  auto weight = owning_array(std::move(data.weight), shape);
  return py::make_tuple(tsdf, weight);
}

/// What Volume.wrench() returns: unpacks as (force_R, torque_R, points); n_cp, scale and the map
/// state as attributes.
struct WrenchResult {
  py::array_t<double> force_R, torque_R;
  py::array_t<ForceRow> points;
  uint32_t n_cp = 0;
  double scale = 1.0;
  py::dict map_state;
  std::string backend;
};

// ---------------------------------------------------------------------------------------------
// Scenes and datasets.

/// The (N, 4, 4) poses T_W_C and (N,) timestamps of N frames, as render() and load_dataset()
/// return them.
template <typename Pose, typename Stamp>
std::pair<py::array_t<double>, py::array_t<double>> pose_arrays(size_t frames, Pose&& pose, Stamp&& stamp) {
  py::array_t<double> poses({static_cast<py::ssize_t>(frames), py::ssize_t{4}, py::ssize_t{4}});
  auto p = poses.mutable_unchecked<3>();
  py::array_t<double> stamps(static_cast<py::ssize_t>(frames));
  for (size_t f = 0; f < frames; ++f) {
    const Eigen::Matrix4d& T = pose(f);
    for (int r = 0; r < 4; ++r) {
      for (int c = 0; c < 4; ++c) p(static_cast<py::ssize_t>(f), r, c) = T(r, c);
    }
    stamps.mutable_at(static_cast<py::ssize_t>(f)) = stamp(f);
  }
  return {poses, stamps};
}

/// The whole volume read back as (tsdf, weight), for tsdf() and weight().
py::tuple whole_volume_arrays(const Volume& v) {
  VolumeData data;
  {
    py::gil_scoped_release release;
    data = v.read({0, 0, 0}, v.config().dims);
  }
  return volume_arrays(std::move(data));
}

py::dict render_scene(const py::object& scene, bool noise, std::optional<int64_t> max_frames,
                      std::optional<std::filesystem::path> base_dir) {
  SceneSpec spec;
  if (py::isinstance<py::dict>(scene)) {
    const std::string text = py::module_::import("json").attr("dumps")(scene).cast<std::string>();
    const std::filesystem::path base = base_dir.value_or(std::filesystem::current_path());
    py::gil_scoped_release release;
    spec = parse_scene_spec(text, base);
  } else if (py::isinstance<py::str>(scene) || py::hasattr(scene, "__fspath__")) {
    const auto file = py::module_::import("os").attr("fspath")(scene).cast<std::string>();
    if (base_dir) invalid("base_dir", "only with a scene dict: a scene file resolves paths from its own folder");
    py::gil_scoped_release release;
    spec = load_scene_spec(file);
  } else {
    throw py::type_error("scene: expected a scene dict (the JSON of host/scene/scene_json.h) or a scene file path");
  }
  size_t frames = spec.T_W_C.size();
  if (max_frames) {
    if (*max_frames < 1) invalid("max_frames", "must be >= 1");
    frames = std::min(frames, static_cast<size_t>(*max_frames));
  }
  if (frames == 0) invalid("scene", "the trajectory has no poses");
  const bool noisy = noise && spec.noise == NoiseModel::kD435;
  const size_t pixels = static_cast<size_t>(spec.K.width) * static_cast<size_t>(spec.K.height);
  std::vector<float> depth(frames * pixels);
  {
    py::gil_scoped_release release;
    for (size_t f = 0; f < frames; ++f) {
      DepthImage clean = render_depth(spec.scene, spec.K, spec.T_W_C[f], spec.min_depth_m, spec.max_depth_m);
      const DepthImage image = noisy ? apply_d435_noise(clean, spec.K.fx, spec.d435, f) : std::move(clean);
      std::memcpy(depth.data() + f * pixels, image.depth_m.data(), pixels * sizeof(float));
    }
  }
  const auto [poses, stamps] = pose_arrays(
      frames, [&](size_t f) -> const Eigen::Matrix4d& { return spec.T_W_C[f]; },
      [&](size_t f) { return spec.timestamps_s[f]; });
  return py::dict(
      "depth"_a = owning_array(std::move(depth), {static_cast<py::ssize_t>(frames), spec.K.height, spec.K.width}),
      "T_W_C"_a = poses, "timestamps_s"_a = stamps, "K"_a = k_matrix(spec.K), "width"_a = spec.K.width,
      "height"_a = spec.K.height, "min_depth_m"_a = spec.min_depth_m, "max_depth_m"_a = spec.max_depth_m,
      "noise"_a = noisy ? "d435" : "none");
}

py::dict load_dataset(const std::filesystem::path& dir, std::optional<int64_t> max_frames) {
  if (max_frames && *max_frames < 1) invalid("max_frames", "must be >= 1");
  TumDataset dataset;
  std::vector<float> depth;
  size_t frames = 0;
  {
    py::gil_scoped_release release;
    dataset = load_tum_dataset(dir);
    frames = dataset.frames.size();
    if (max_frames) frames = std::min(frames, static_cast<size_t>(*max_frames));
    const Intrinsics& K = dataset.camera.K;
    const size_t pixels = static_cast<size_t>(K.width) * static_cast<size_t>(K.height);
    depth.resize(frames * pixels);
    for (size_t f = 0; f < frames; ++f) {
      const DepthImage image = load_depth_png(dataset.frames[f].depth_path, dataset.camera.depth_scale, &K);
      std::memcpy(depth.data() + f * pixels, image.depth_m.data(), pixels * sizeof(float));
    }
  }
  const Intrinsics& K = dataset.camera.K;
  const auto [poses, stamps] = pose_arrays(
      frames, [&](size_t f) -> const Eigen::Matrix4d& { return dataset.frames[f].T_W_C; },
      [&](size_t f) { return dataset.frames[f].timestamp_s; });
  py::list warnings;
  for (const std::string& w : dataset.warnings) warnings.append(w);
  auto optional_real = [](const std::optional<double>& v) { return v ? py::object(py::float_(*v)) : py::none(); };
  return py::dict("depth"_a = owning_array(std::move(depth), {static_cast<py::ssize_t>(frames), K.height, K.width}),
                  "T_W_C"_a = poses, "timestamps_s"_a = stamps, "K"_a = k_matrix(K), "width"_a = K.width,
                  "height"_a = K.height, "depth_scale"_a = dataset.camera.depth_scale,
                  "min_depth_m"_a = optional_real(dataset.camera.min_depth_m),
                  "max_depth_m"_a = optional_real(dataset.camera.max_depth_m),
                  "dropped_unassociated"_a = dataset.dropped_unassociated, "warnings"_a = warnings);
}

}  // namespace
}  // namespace forcefield::python

PYBIND11_MODULE(_forcefield, m) {
  using namespace forcefield;
  using namespace forcefield::python;
  m.doc() =
      "forcefield: projective TSDF fusion on any Vulkan device and force vectors at control points "
      "(Bien et al.). World frame W, camera frame C (OpenCV: x right, y down, z forward), SI units; "
      "forces are the paper's inverse-distance forces in 1/m.";
  register_errors(m);
  PYBIND11_NUMPY_DTYPE(ForceRow, x, y, z, fx, fy, fz, d, gx, gy, gz, observed_fraction, filled, status, observed_count);

  // ------------------------------------------------------------------------------------------
  m.def(
      "devices",
      [](bool validation) {
        EngineOptions options;
        options.enable_validation = validation;
        std::vector<DeviceInfo> devices;
        {
          py::gil_scoped_release release;
          devices = enumerate_devices(options);
        }
        py::list out;
        for (const DeviceInfo& d : devices) out.append(device_dict(d));
        return out;
      },
      py::kw_only(), "validation"_a = false,
      "Every Vulkan device with its driver, the limits forcefield sizes its resources by, and whether it is "
      "suitable (else `rejection` says why), as `forcefield devices` prints them. A list of dicts.");

  py::dict status_bits;
  status_bits["ok"] = force_status::kOk;
  status_bits["outside_volume"] = force_status::kOutsideVolume;
  status_bits["insufficiently_observed"] = force_status::kInsufficientlyObserved;
  status_bits["inside_object"] = force_status::kInsideObject;
  status_bits["zero_gradient"] = force_status::kZeroGradient;
  status_bits["distance_fallback"] = force_status::kDistanceFallback;
  m.attr("STATUS") = status_bits;
  m.def(
      "status_names", [](uint32_t status) { return force_status::names(status); }, "status"_a,
      "The bits of a force row's `status` as names joined by '|' (e.g. 'ok|inside_object'), as `forcefield query` "
      "writes them.");
  m.attr("MAX_CONTROL_POINTS") = kMaxControlPoints;
  m.attr("FORCE_ROW_DTYPE") = py::dtype::of<ForceRow>();
  m.attr("MAX_NEIGHBOURHOOD_SIZE") = kMaxNeighbourhoodSize;

  // ------------------------------------------------------------------------------------------
  py::class_<Engine, std::shared_ptr<Engine>>(
      m, "Engine", "A Vulkan instance, the chosen device and its queues. Any thread may use it; volumes keep it alive.")
      .def(py::init([](std::optional<std::string> device, bool validation) {
             EngineOptions options;
             if (device) options.device_substring = *device;
             options.enable_validation = validation;
             py::gil_scoped_release release;
             return std::make_shared<Engine>(options);
           }),
           "device"_a = py::none(), "validation"_a = false,
           "device: the first suitable device whose name contains this (case-insensitive); None = "
           "$FORCEFIELD_DEVICE, else the best (discrete > integrated > virtual > CPU). validation: enable "
           "VK_LAYER_KHRONOS_validation and record its messages (validation_messages()); an error when the layer "
           "is not installed.")
      .def_property_readonly(
          "device", [](const Engine& e) { return device_dict(e.device()); },
          "The chosen device (a dict as devices() lists it).")
      .def_property_readonly("validation_enabled", &Engine::validation_enabled)
      .def_property_readonly("separate_query_queue", &Engine::separate_query_queue,
                             "Whether device-side force queries have a queue of their own.")
      .def("validation_messages", &Engine::validation_messages,
           "Validation-layer warnings and errors recorded since creation or the last clear.")
      .def("clear_validation_messages", &Engine::clear_validation_messages)
      .def("__repr__", [](const Engine& e) { return "<forcefield.Engine on " + e.device().name + ">"; });

  // ------------------------------------------------------------------------------------------
  py::class_<WrenchResult>(m, "WrenchResult", "Volume.wrench()'s result: unpacks as (force_R, torque_R, points).")
      .def_readonly("force_R", &WrenchResult::force_R,
                    "F_ext of eq. 16–18 in R's axes, 1/m (force units): the MEAN of the contributing points' forces "
                    "(eq. 16 divides by n_cp), clamped.")
      .def_readonly("torque_R", &WrenchResult::torque_R,
                    "T_ext about R's origin, force units · m: the mean of p_i × F_i over the contributing points.")
      .def_readonly("points", &WrenchResult::points, "Per-point results, as Volume.forces() returns them.")
      .def_readonly("n_cp", &WrenchResult::n_cp, "Control points that contributed (status has 'ok').")
      .def_readonly("scale", &WrenchResult::scale, "The clamping factor applied to the wrench (1 = none).")
      .def_readonly("map_state", &WrenchResult::map_state,
                    "The volume's map state the forces saw: frames, frame_id, stamp_ns, camera_id of the newest frame.")
      .def_readonly("backend", &WrenchResult::backend, "Where the forces were computed: 'device' or 'host'.")
      .def("__repr__",
           [](const WrenchResult& w) {
             auto text = [](const py::array_t<double>& v) {
               return "(" + std::to_string(v.at(0)) + ", " + std::to_string(v.at(1)) + ", " + std::to_string(v.at(2)) +
                      ")";
             };
             return "<forcefield.WrenchResult force_R=" + text(w.force_R) + " torque_R=" + text(w.torque_R) +
                    " n_cp=" + std::to_string(w.n_cp) + " scale=" + std::to_string(w.scale) + ">";
           })
      .def("__len__", [](const WrenchResult&) { return 3; })
      .def("__iter__", [](const WrenchResult& w) { return py::iter(py::make_tuple(w.force_R, w.torque_R, w.points)); })
      .def("__getitem__", [](const WrenchResult& w, int i) -> py::object {
        if (i < 0) i += 3;
        if (i == 0) return w.force_R;
        if (i == 1) return w.torque_R;
        if (i == 2) return w.points;
        throw py::index_error("WrenchResult has 3 items: force_R, torque_R, points");
      });

  // ------------------------------------------------------------------------------------------
  py::class_<Volume>(m, "Volume",
                     "A dense TSDF volume on the engine's device with its integrator. Voxel [i, j, k] has its centre "
                     "at min_corner_m + voxel_size_m * (i + 1/2, j + 1/2, k + 1/2) (world frame, metres); arrays "
                     "are (nx, ny, nz), C order. Any Python thread may call any method (docs/python.md: threading).")
      .def(py::init([](std::shared_ptr<Engine> engine, const py::object& dims, double voxel_size_m,
                       const py::object& min_corner_m, double truncation_m, const std::string& merge, double exp_n,
                       double max_weight, const std::string& storage, const std::string& exp_weight,
                       bool first_weight_one) {
             if (!engine) throw py::type_error("engine: expected a forcefield.Engine");
             const VolumeConfig config = parse_volume_config(dims, voxel_size_m, min_corner_m, truncation_m, merge,
                                                             exp_n, max_weight, storage, exp_weight, first_weight_one);
             py::gil_scoped_release release;
             return std::make_unique<Volume>(std::move(engine), config);
           }),
           "engine"_a, "dims"_a, "voxel_size_m"_a, "min_corner_m"_a, "truncation_m"_a, py::kw_only(),
           "merge"_a = "average", "exp_n"_a = 3.0, "max_weight"_a = 0.0, "storage"_a = "float32",
           "exp_weight"_a = "magnitude", "first_weight_one"_a = false,
           "dims: voxels along x, y, z (an int for a cube); voxel_size_m: voxel edge, m; min_corner_m: world corner "
           "of voxel [0, 0, 0], m; truncation_m: mu, m (>= one voxel); merge: 'average' | 'minimum' | 'exp' (eq. 5 "
           "with exp_n); max_weight: cap on the accumulated weight (0 = none); storage: 'float32' (8 bytes/voxel) | "
           "'compact16' (4); exp_weight: eq. 5 read with |f| ('magnitude') or 'as-printed'; first_weight_one: eq. 3 "
           "literally (docs/paper_literal.md). Raises DeviceLimitError before allocating when the volume does not fit "
           "the device.")
      .def(
          "integrate",
          [](Volume& v, const py::object& depth, const py::object& K, const py::object& T_W_C,
             std::optional<double> depth_scale, double min_depth_m, double max_depth_m, int64_t frame_id,
             int64_t stamp_ns, int64_t camera_id, double forget_rate, double forget_threshold_mu,
             const std::string& forget_came) {
            const DepthImage image = parse_depth(depth, depth_scale);
            const Intrinsics intrinsics = parse_intrinsics(K, image.width, image.height);
            const Eigen::Matrix4d pose = parse_pose(T_W_C, "T_W_C", "camera to world");
            IntegrationParams params;
            params.min_depth_m = min_depth_m;
            params.max_depth_m = max_depth_m;
            if (!std::isfinite(min_depth_m) || min_depth_m < 0) invalid("min_depth_m", "must be finite and >= 0");
            if (std::isnan(max_depth_m) || !(max_depth_m > min_depth_m)) {
              invalid("max_depth_m", "must be > min_depth_m (" + std::to_string(min_depth_m) + " m)");
            }
            if (!std::isfinite(forget_rate) || forget_rate < 0 || forget_rate >= 1) {
              invalid("forget_rate", "must be finite in [0, 1)");
            }
            if (!std::isfinite(forget_threshold_mu) || forget_threshold_mu < 0 || forget_threshold_mu >= 2) {
              invalid("forget_threshold_mu", "must be finite in [0, 2)");
            }
            params.forget_rate = forget_rate;
            params.forget_threshold_mu = forget_threshold_mu;
            try {
              params.forget_came = parse_forget_came(forget_came);
            } catch (const Error&) {
              invalid("forget_came", "expected 'seen-through' or 'always', got '" + forget_came + "'");
            }
            py::gil_scoped_release release;
            if (camera_id < -1) invalid("camera_id", "must be >= 0, or -1 for not given");
            v.integrate(image, intrinsics, pose, params, FrameStamp{frame_id, stamp_ns, camera_id});
          },
          "depth"_a, "K"_a, "T_W_C"_a, py::kw_only(), "depth_scale"_a = py::none(), "min_depth_m"_a = 0.0,
          "max_depth_m"_a = 10.0, "frame_id"_a = -1, "stamp_ns"_a = -1, "camera_id"_a = -1, "forget_rate"_a = 0.0,
          "forget_threshold_mu"_a = 0.5, "forget_came"_a = "seen-through",
          "Fuses one depth image into the volume and returns when it is fused (the GIL is released meanwhile). "
          "depth: (H, W) float32 metres (NaN, 0 = invalid) or uint16 raw with depth_scale (raw units per metre); "
          "C order. K: 3x3 [[fx, 0, cx], [0, fy, cy], [0, 0, 1]] or (fx, fy, cx, cy), pixels, pixel centres at "
          "integers. T_W_C: 4x4 camera-to-world pose, metres (camera: x right, y down, z forward). Pixels with "
          "depth <= min_depth_m or > max_depth_m are invalid. frame_id, stamp_ns, camera_id (>= 0, or -1 for "
          "not given): the frame's name and camera in map_state. "
          "forget_rate, forget_threshold_mu, forget_came: forgetting for scenes that change (as fuse's "
          "--forget-rate, --forget-threshold-mu, --forget-came 'seen-through' | 'always'; docs/merging.md), "
          "rate 0 = off. Bad input raises and changes nothing.")
      .def(
          "read",
          [](const Volume& v, const py::object& origin, const py::object& dims) {
            const auto o = as_index3(origin, "origin", false, 0);
            std::array<int64_t, 3> d;
            if (dims.is_none()) {
              for (int a = 0; a < 3; ++a) {
                d[static_cast<size_t>(a)] = v.config().dims[static_cast<size_t>(a)] - o[static_cast<size_t>(a)];
              }
            } else {
              d = as_index3(dims, "dims", false, 1);
            }
            for (int a = 0; a < 3; ++a) {
              const auto i = static_cast<size_t>(a);
              if (o[i] + d[i] > v.config().dims[i] || d[i] < 1) {
                invalid("dims", "the box [origin, origin + dims) must lie inside the volume's (" +
                                    std::to_string(v.config().dims[0]) + ", " + std::to_string(v.config().dims[1]) +
                                    ", " + std::to_string(v.config().dims[2]) + ") voxels");
              }
            }
            VolumeData data;
            {
              py::gil_scoped_release release;
              data = v.read(o, d);
            }
            return volume_arrays(std::move(data));
          },
          "origin"_a = py::make_tuple(0, 0, 0), "dims"_a = py::none(),
          "(tsdf, weight) of the box [origin, origin + dims) as (dx, dy, dz) float32 arrays: tsdf in metres "
          "(mu where unobserved), weight 0 where unobserved. dims None = up to the volume's far corner.")
      .def(
          "tsdf", [](const Volume& v) { return py::object(whole_volume_arrays(v)[0]); },
          "The whole volume's signed distance, (nx, ny, nz) float32, metres within ±mu (mu where unobserved).")
      .def(
          "weight", [](const Volume& v) { return py::object(whole_volume_arrays(v)[1]); },
          "The whole volume's accumulated weight, (nx, ny, nz) float32, 0 where unobserved.")
      .def(
          "write",
          [](Volume& v, const py::object& tsdf, const py::object& weight, const py::object& origin) {
            const std::string expected = "a (dx, dy, dz) float32 array";
            py::array t = require_array(tsdf, "tsdf", expected + " of metres", {py::dtype::of<float>()}, 3);
            py::array w = require_array(weight, "weight", expected + " of weights", {py::dtype::of<float>()}, 3);
            for (int a = 0; a < 3; ++a) {
              if (t.shape(a) != w.shape(a)) {
                invalid("weight", "shape " + shape_text(w) + " differs from tsdf's " + shape_text(t));
              }
            }
            const auto o = as_index3(origin, "origin", false, 0);
            VolumeData data = VolumeData::box(o, {t.shape(0), t.shape(1), t.shape(2)});
            std::memcpy(data.tsdf_m.data(), t.data(), data.tsdf_m.size() * sizeof(float));
            std::memcpy(data.weight.data(), w.data(), data.weight.size() * sizeof(float));
            py::gil_scoped_release release;
            v.write(data);
          },
          "tsdf"_a, "weight"_a, "origin"_a = py::make_tuple(0, 0, 0),
          "Uploads a box of voxels at origin (tsdf metres within ±mu where observed, weight >= 0, 0 = "
          "unobserved). Validated first; on error nothing changes.")
      .def(
          "reset",
          [](Volume& v) {
            py::gil_scoped_release release;
            v.reset();
          },
          "Marks every voxel unobserved; frames_integrated returns to 0.")
      .def(
          "save",
          [](const Volume& v, const std::filesystem::path& dir) {
            py::gil_scoped_release release;
            v.save(dir);
          },
          "dir"_a,
          "Writes tsdf.npy, weight.npy and volume.json (the `forcefield fuse` output format) into dir, atomically: "
          "dir then holds either its previous forcefield output or this one. A folder that is not a forcefield "
          "output is refused (IoError).")
      .def_static(
          "load",
          [](std::shared_ptr<Engine> engine, const std::filesystem::path& dir) {
            if (!engine) throw py::type_error("engine: expected a forcefield.Engine");
            int format_version = 0;
            std::unique_ptr<Volume> volume;
            {
              py::gil_scoped_release release;
              volume = Volume::load(std::move(engine), dir, &format_version);
            }
            if (format_version < 2) {
              py::module_::import("warnings")
                  .attr("warn")(dir.string() + "/volume.json is an older format without array sizes and checksums");
            }
            return volume;
          },
          "engine"_a, "dir"_a,
          "A volume from a folder written by `forcefield fuse` or save(): the same config, voxels and frame count.")
      .def(
          "forces",
          [](Volume& v, const py::object& points, int n, int step, std::optional<double> sigma, double min_observed,
             double f_max, const std::string& clamp, const std::string& distance, const std::string& fill,
             bool truncated_unobserved, const std::string& inside, const std::string& backend) {
            const std::vector<Eigen::Vector3d> p = parse_points(points);
            const ForceParams params = parse_force_params(n, step, sigma, min_observed, f_max, clamp, distance, fill,
                                                          truncated_unobserved, inside);
            const ForceBackend b = parse_backend(backend);
            ForceCall call;
            {
              py::gil_scoped_release release;
              call = v.forces(p, params, b);
            }
            return force_rows(p, call.results);
          },
          "points"_a, py::kw_only(), "n"_a = 3, "step"_a = 2, "sigma"_a = py::none(), "min_observed"_a = 0.5,
          "f_max"_a = 100.0, "clamp"_a = "tanh", "distance"_a = "trilinear", "fill"_a = "plane",
          "truncated_unobserved"_a = false, "inside"_a = "push-out", "backend"_a = "auto",
          "Force vectors (eq. 6–15) at control points, with `forcefield query`'s options and defaults. points: "
          "(N, 3) x, y, z, world frame, metres, N <= MAX_CONTROL_POINTS. Returns a structured array with fields x, "
          "y, z, fx, fy, fz (1/m, world axes), d (m), gx, gy, gz (m/m), observed_fraction, filled, status "
          "(STATUS bits; status_names()), observed_count. The GIL is released; forces may run while another "
          "thread integrates.")
      .def(
          "wrench",
          [](Volume& v, const py::object& points, const py::object& T_W_R, double wrench_max, int n, int step,
             std::optional<double> sigma, double min_observed, double f_max, const std::string& clamp,
             const std::string& distance, const std::string& fill, bool truncated_unobserved, const std::string& inside,
             const std::string& wrench_mean, const std::string& backend) {
            const std::vector<Eigen::Vector3d> p = parse_points(points);
            const Eigen::Matrix4d T =
                T_W_R.is_none() ? Eigen::Matrix4d::Identity() : parse_pose(T_W_R, "T_W_R", "reference frame to world");
            if (!std::isfinite(wrench_max) || wrench_max <= 0) invalid("wrench_max", "must be finite and > 0");
            const ForceParams params = parse_force_params(n, step, sigma, min_observed, f_max, clamp, distance, fill,
                                                          truncated_unobserved, inside, wrench_mean);
            const ForceBackend b = parse_backend(backend);
            ForceCall call;
            Wrench w;
            {
              py::gil_scoped_release release;
              call = v.forces(p, params, b);
              w = combine_wrench(call.results, p, T, wrench_max, params.wrench_mean);
            }
            WrenchResult out;
            out.force_R = vector3_array(w.force_R);
            out.torque_R = vector3_array(w.torque_R);
            out.points = force_rows(p, call.results);
            out.n_cp = w.n_cp;
            out.scale = w.scale;
            out.map_state = map_state_dict(call.map_state);
            out.backend = to_string(call.backend);
            return out;
          },
          "points"_a, "T_W_R"_a = py::none(), "wrench_max"_a = 100.0, py::kw_only(), "n"_a = 3, "step"_a = 2,
          "sigma"_a = py::none(), "min_observed"_a = 0.5, "f_max"_a = 100.0, "clamp"_a = "tanh",
          "distance"_a = "trilinear", "fill"_a = "plane", "truncated_unobserved"_a = false, "inside"_a = "push-out",
          "wrench_mean"_a = "contributing", "backend"_a = "auto",
          "forces() plus their wrench (eq. 16–18) about the frame R at pose T_W_R (4x4, R to world; None = "
          "identity), clamped to wrench_max (query's --wrench-max; f_max is Psi's saturation, as in query). "
          "Returns a WrenchResult that unpacks as (force_R, torque_R, points).")
      .def(
          "mesh",
          [](const Volume& v, double iso_m, double min_weight, bool skip_truncated) {
            MeshOptions options;
            options.iso_m = iso_m;
            options.min_weight = min_weight;
            options.skip_truncated = skip_truncated;
            if (!std::isfinite(iso_m)) invalid("iso_m", "must be finite");
            if (!std::isfinite(min_weight)) invalid("min_weight", "must be finite");
            TriangleMesh mesh;
            {
              py::gil_scoped_release release;
              mesh = v.mesh(options);
            }
            const auto nv = static_cast<py::ssize_t>(mesh.vertices_W.size());
            const auto nf = static_cast<py::ssize_t>(mesh.faces.size());
            py::array_t<double> vertices({nv, py::ssize_t{3}});
            auto vv = vertices.mutable_unchecked<2>();
            for (py::ssize_t i = 0; i < nv; ++i) {
              for (int a = 0; a < 3; ++a) vv(i, a) = mesh.vertices_W[static_cast<size_t>(i)](a);
            }
            py::array_t<int32_t> triangles({nf, py::ssize_t{3}});
            auto tv = triangles.mutable_unchecked<2>();
            for (py::ssize_t i = 0; i < nf; ++i) {
              for (int a = 0; a < 3; ++a) tv(i, a) = mesh.faces[static_cast<size_t>(i)][static_cast<size_t>(a)];
            }
            return py::make_tuple(vertices, triangles);
          },
          py::kw_only(), "iso_m"_a = 0.0, "min_weight"_a = 0.0, "skip_truncated"_a = false,
          "The zero crossing as (vertices (V, 3) float64, world metres; triangles (F, 3) int32), wound "
          "counter-clockwise seen from free space: what open3d.geometry.TriangleMesh(Vector3dVector(vertices), "
          "Vector3iVector(triangles)) and matplotlib's plot_trisurf take. Marching tetrahedra (figures/mesh.h).")
      .def_property_readonly(
          "config", [](const Volume& v) { return config_dict(v.config()); },
          "dims, voxel_size_m, min_corner_m, truncation_m, merge, exp_n, max_weight, storage.")
      .def_property_readonly(
          "dims",
          [](const Volume& v) { return py::make_tuple(v.config().dims[0], v.config().dims[1], v.config().dims[2]); })
      .def_property_readonly("frames_integrated", &Volume::frames_integrated,
                             "Frames fused since creation or reset() (a loaded volume counts the frames it held).")
      .def_property_readonly(
          "map_state", [](const Volume& v) { return map_state_dict(v.map_state()); },
          "frames, frame_id, stamp_ns and camera_id of the newest fused frame, and the write generation.")
      .def_property_readonly("last_integration_gpu_ms", &Volume::last_integration_gpu_ms,
                             "GPU time of the last frame from timestamps, ms (negative where unsupported).")
      .def_property_readonly("last_integration_host_ms", &Volume::last_integration_host_ms,
                             "Wall time of the last integrate() inside the engine call, ms (no Python around it).")
      .def_property_readonly(
          "last_block_stats",
          [](const Volume& v) -> py::object {
            ProjectiveIntegrator::BlockStats stats;
            {
              py::gil_scoped_release release;
              stats = v.last_block_stats();
            }
            if (!stats.available) return py::none();
            return py::dict("skipped"_a = stats.skipped, "free_space"_a = stats.free_space,
                            "general"_a = stats.general);
          },
          "How the last integrate() classified the volume's 8³ blocks: skipped (outside the frustum, no depth, "
          "beyond mu behind the surface), free_space (merged +mu without projecting), general (per-voxel "
          "projection); None where the device cannot show them (a discrete GPU) or before the first frame.")
      .def_property_readonly("last_forces_host_ms", &Volume::last_forces_host_ms,
                             "Wall time of the last forces()/wrench() inside the engine call, ms (no Python around "
                             "it).")
      .def_property_readonly("engine", [](const Volume& v) { return v.engine(); })
      .def("__repr__", [](const Volume& v) {
        const VolumeConfig& c = v.config();
        return "<forcefield.Volume " + std::to_string(c.dims[0]) + "x" + std::to_string(c.dims[1]) + "x" +
               std::to_string(c.dims[2]) + ", voxel " + std::to_string(c.voxel_size_m) + " m, " + to_string(c.merge) +
               ", " + std::to_string(v.frames_integrated()) + " frames>";
      });

  // ------------------------------------------------------------------------------------------
  m.def("render", &render_scene, "scene"_a, py::kw_only(), "noise"_a = true, "max_frames"_a = py::none(),
        "base_dir"_a = py::none(),
        "Ray-casts a scene (a dict in the JSON form of host/scenes/*.json, or a scene file path) along its "
        "trajectory, with its D435 noise model unless noise=False: what `forcefield render` writes, before the "
        "16-bit PNG rounding. max_frames keeps the FIRST N poses of the trajectory (as `forcefield render "
        "--max-frames`); to spread fewer frames over the whole arc render all and pick. Returns a dict: depth (N, H, "
        "W) float32 metres (0 = no hit), T_W_C (N, 4, 4), "
        "timestamps_s (N,), K (3, 3), width, height, min_depth_m, max_depth_m, noise ('d435' | 'none'). base_dir "
        "resolves a dict's relative poses file (default: the working directory).");
  m.def("load_dataset", &load_dataset, "dir"_a, py::kw_only(), "max_frames"_a = py::none(),
        "Reads a dataset in the TUM RGB-D layout as `forcefield fuse` does (depth.txt, depth/*.png, "
        "groundtruth.txt associated within 20 ms, camera.json): depth (N, H, W) float32 metres, T_W_C (N, 4, 4), "
        "timestamps_s, K, width, height, depth_scale, min_depth_m, max_depth_m (None when camera.json has none), "
        "dropped_unassociated, warnings.");
  m.def("default_sigma", &default_sigma_samples, "n"_a, "The default sigma of the kernels for size n: n / 6 samples.");
}
