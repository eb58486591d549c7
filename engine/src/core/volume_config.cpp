#include "forcefield/volume_config.h"

#include <algorithm>
#include <cmath>
#include <sstream>

#include "forcefield/error.h"
#include "forcefield/host_memory.h"

namespace forcefield {

MergeScheme parse_merge_scheme(std::string_view name) {
  if (name == "average") return MergeScheme::kAverage;
  if (name == "minimum") return MergeScheme::kMinimum;
  if (name == "exp") return MergeScheme::kExp;
  throw Error(ErrorCode::kUnknownMergeScheme,
              "unknown merge scheme '" + std::string(name) + "' (expected average, minimum or exp)");
}

const char* to_string(MergeScheme scheme) noexcept {
  switch (scheme) {
    case MergeScheme::kAverage: return "average";
    case MergeScheme::kMinimum: return "minimum";
    case MergeScheme::kExp: return "exp";
  }
  return "unknown";
}

VoxelStorage parse_voxel_storage(std::string_view name) {
  if (name == "float32") return VoxelStorage::kFloat32;
  if (name == "compact16") return VoxelStorage::kCompact16;
  throw Error(ErrorCode::kInvalidArgument,
              "unknown voxel storage '" + std::string(name) + "' (expected float32 or compact16)");
}

const char* to_string(VoxelStorage storage) noexcept {
  switch (storage) {
    case VoxelStorage::kFloat32: return "float32";
    case VoxelStorage::kCompact16: return "compact16";
  }
  return "unknown";
}

ExpWeightReading parse_exp_weight_reading(std::string_view name) {
  if (name == "magnitude") return ExpWeightReading::kMagnitude;
  if (name == "as-printed") return ExpWeightReading::kAsPrinted;
  throw Error(ErrorCode::kInvalidArgument,
              "unknown eq. 5 reading '" + std::string(name) + "' (expected magnitude or as-printed)");
}

const char* to_string(ExpWeightReading reading) noexcept {
  switch (reading) {
    case ExpWeightReading::kMagnitude: return "magnitude";
    case ExpWeightReading::kAsPrinted: return "as-printed";
  }
  return "unknown";
}

ForgetCame parse_forget_came(std::string_view name) {
  if (name == "seen-through") return ForgetCame::kSeenThrough;
  if (name == "always") return ForgetCame::kAlways;
  throw Error(ErrorCode::kInvalidArgument,
              "unknown forgetting 'came' rule '" + std::string(name) + "' (expected seen-through or always)");
}

const char* to_string(ForgetCame came) noexcept {
  switch (came) {
    case ForgetCame::kSeenThrough: return "seen-through";
    case ForgetCame::kAlways: return "always";
  }
  return "unknown";
}

VolumeConfig VolumeConfig::cube(int64_t resolution, double size_m, double truncation_m,
                                const Eigen::Vector3d& min_corner_m) {
  VolumeConfig c;
  c.dims = {resolution, resolution, resolution};
  c.voxel_size_m = resolution > 0 ? size_m / static_cast<double>(resolution) : 0.0;
  c.min_corner_m = min_corner_m;
  c.truncation_distance_m = truncation_m;
  return c;
}

void validate(const VolumeConfig& c) {
  auto fail = [](const std::string& what) { throw Error(ErrorCode::kInvalidArgument, what); };
  for (int a = 0; a < 3; ++a) {
    if (c.dims[a] <= 0) {
      fail("volume dims must be positive, got " + std::to_string(c.dims[0]) + "," + std::to_string(c.dims[1]) + "," +
           std::to_string(c.dims[2]));
    }
  }
  if (!std::isfinite(c.voxel_size_m) || c.voxel_size_m <= 0) {
    fail("voxel_size_m must be finite and > 0, got " + std::to_string(c.voxel_size_m));
  }
  if (!c.min_corner_m.allFinite()) fail("min_corner_m must be finite");
  if (!std::isfinite(c.truncation_distance_m) || c.truncation_distance_m <= 0) {
    fail("truncation distance must be finite and > 0, got " + std::to_string(c.truncation_distance_m));
  }
  if (c.truncation_distance_m < c.voxel_size_m) {
    std::ostringstream os;
    os << "truncation distance " << c.truncation_distance_m << " m is smaller than one voxel (" << c.voxel_size_m
       << " m)";
    fail(os.str());
  }
  switch (c.merge) {
    case MergeScheme::kAverage:
    case MergeScheme::kMinimum: break;
    case MergeScheme::kExp:
      if (!std::isfinite(c.exp_n) || c.exp_n <= 0) {
        fail("exp merge parameter n must be finite and > 0, got " + std::to_string(c.exp_n));
      }
      break;
    default:
      throw Error(ErrorCode::kUnknownMergeScheme,
                  "unknown merge scheme value " + std::to_string(static_cast<uint32_t>(c.merge)));
  }
  if (!std::isfinite(c.max_weight) || c.max_weight < 0) {
    fail("max_weight must be finite and >= 0 (0 = no cap), got " + std::to_string(c.max_weight));
  }
  if (c.storage != VoxelStorage::kFloat32 && c.storage != VoxelStorage::kCompact16) {
    fail("unknown voxel storage value " + std::to_string(static_cast<uint32_t>(c.storage)));
  }
  if (c.exp_weight != ExpWeightReading::kMagnitude && c.exp_weight != ExpWeightReading::kAsPrinted) {
    fail("unknown eq. 5 reading value " + std::to_string(static_cast<uint32_t>(c.exp_weight)));
  }
}

void validate(const IntegrationParams& p) {
  if (!std::isfinite(p.min_depth_m) || p.min_depth_m < 0 || std::isnan(p.max_depth_m) ||
      p.max_depth_m <= p.min_depth_m) {
    throw Error(ErrorCode::kInvalidArgument, "integration depth range must satisfy 0 <= min_depth_m < max_depth_m");
  }
  if (!std::isfinite(p.forget_rate) || p.forget_rate < 0 || p.forget_rate >= 1) {
    throw Error(ErrorCode::kInvalidArgument,
                "forget_rate must be finite in [0, 1) (the fraction of a voxel's weight a contradiction removes)");
  }
  if (!std::isfinite(p.forget_threshold_mu) || p.forget_threshold_mu < 0 || p.forget_threshold_mu >= 2) {
    throw Error(ErrorCode::kInvalidArgument,
                "forget_threshold_mu must be finite in [0, 2) (how far, in units of mu, an observation must "
                "disagree with a voxel to contradict it)");
  }
  if (!std::isfinite(p.robot_hidden_decay_rate) || p.robot_hidden_decay_rate < 0 || p.robot_hidden_decay_rate >= 1) {
    throw Error(ErrorCode::kInvalidArgument,
                "robot_hidden_decay_rate must be finite in [0, 1) (the fraction of its weight a voxel the robot "
                "hides loses per frame)");
  }
  if (p.forget_came != ForgetCame::kSeenThrough && p.forget_came != ForgetCame::kAlways) {
    throw Error(ErrorCode::kInvalidArgument, "forget_came must be ForgetCame::kSeenThrough or ForgetCame::kAlways");
  }
}

ForgetFixedPoint forget_fixed_point(const IntegrationParams& p) {
  ForgetFixedPoint q;
  if (p.forget_rate > 0) q.rate_q = static_cast<uint32_t>(std::clamp(std::round(p.forget_rate * 4096.0), 0.0, 4095.0));
  if (p.robot_hidden_decay_rate > 0) {
    q.hidden_rate_q = static_cast<uint32_t>(std::clamp(std::round(p.robot_hidden_decay_rate * 4096.0), 0.0, 4095.0));
  }
  if (p.forget_threshold_mu > 0) {
    q.threshold_q = static_cast<uint32_t>(std::clamp(std::round(p.forget_threshold_mu * 2048.0), 0.0, 4095.0));
  }
  return q;
}

VolumeData VolumeData::box(const std::array<int64_t, 3>& origin, const std::array<int64_t, 3>& dims) {
  VolumeData out;
  out.origin = origin;
  out.dims = dims;
  const auto count = static_cast<size_t>(dims[0] * dims[1] * dims[2]);
  for (std::vector<float>* values : {&out.tsdf_m, &out.weight}) {
    values->reserve(count);  // allocated, not yet touched
    (void)advise_huge_pages(values->data(), count * sizeof(float));
    values->resize(count);
  }
  return out;
}

}  // namespace forcefield
