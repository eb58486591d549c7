// The paper's experiment (host/demo): its scene and control points, the pipeline end to end at a
// small resolution (render → dataset on disk → fuse on the GPU → force query), and the --quick
// demo writing every output.
#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <string>

#include <opencv2/imgcodecs.hpp>

#include "dataset/tum_dataset.h"
#include "dataset/volume_io.h"
#include "demo/experiment.h"
#include "demo/findings.h"
#include "demo/report.h"
#include "forcefield/force_query.h"
#include "forcefield/projective_integrator.h"
#include "forcefield/tsdf_volume.h"
#include "scene/d435_noise.h"
#include "scene/scene_json.h"
#include "vulkan_test.h"

namespace forcefield {
namespace {

/// A scratch directory for one test, removed afterwards (FORCEFIELD_KEEP_TEST_FILES keeps it).
class Scratch {
 public:
  Scratch() {
    const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
    path_ = std::filesystem::temp_directory_path() /
            ("forcefield_test_demo_" + std::to_string(::getpid()) + "_" + (info ? std::string(info->name()) : "x"));
    std::filesystem::remove_all(path_);
    std::filesystem::create_directories(path_);
  }
  ~Scratch() {
    std::error_code ec;
    if (!std::getenv("FORCEFIELD_KEEP_TEST_FILES")) std::filesystem::remove_all(path_, ec);
  }
  Scratch(const Scratch&) = delete;
  Scratch& operator=(const Scratch&) = delete;
  const std::filesystem::path& path() const { return path_; }

 private:
  std::filesystem::path path_;
};

std::filesystem::path paper_scene_file() {
  return std::filesystem::path(FORCEFIELD_SOURCE_DIR) / "host" / "scenes" / "paper_cylinder.json";
}

TEST(DemoScene, BuiltInSceneEqualsThePaperSceneFile) {
  const SceneSpec file = load_scene_spec(paper_scene_file());
  const SceneSpec built = demo::paper_scene_spec();
  EXPECT_EQ(built.K.width, file.K.width);
  EXPECT_EQ(built.K.height, file.K.height);
  EXPECT_EQ(built.K.fx, file.K.fx);
  EXPECT_EQ(built.K.fy, file.K.fy);
  EXPECT_EQ(built.K.cx, file.K.cx);
  EXPECT_EQ(built.K.cy, file.K.cy);
  EXPECT_EQ(built.min_depth_m, file.min_depth_m);
  EXPECT_EQ(built.max_depth_m, file.max_depth_m);
  EXPECT_EQ(built.noise, file.noise);
  EXPECT_EQ(built.d435.subpixel, file.d435.subpixel);
  EXPECT_EQ(built.d435.baseline_m, file.d435.baseline_m);
  EXPECT_EQ(built.d435.seed, file.d435.seed);
  EXPECT_EQ(built.d435.quantisation_m, file.d435.quantisation_m);
  EXPECT_EQ(built.d435.left_band, file.d435.left_band);
  EXPECT_EQ(built.d435.shadows, file.d435.shadows);
  EXPECT_EQ(built.d435.shadow_edge_probability, file.d435.shadow_edge_probability);
  EXPECT_EQ(built.d435.flying_pixel_probability, file.d435.flying_pixel_probability);
  EXPECT_EQ(built.d435.flying_min_disparity_px, file.d435.flying_min_disparity_px);
  ASSERT_EQ(built.T_W_C.size(), file.T_W_C.size());
  for (size_t i = 0; i < built.T_W_C.size(); ++i) {
    EXPECT_LT((built.T_W_C[i] - file.T_W_C[i]).cwiseAbs().maxCoeff(), 1e-12) << "pose " << i;
    EXPECT_EQ(built.timestamps_s[i], file.timestamps_s[i]);
  }
  // Same geometry: the signed distance agrees on a grid around the cylinder.
  for (double x = -0.1; x <= 0.1; x += 0.01)
    for (double z = -0.05; z <= 0.2; z += 0.01) {
      const Eigen::Vector3d p(x, 0.3 * x, z);
      EXPECT_NEAR(built.scene.signed_distance(p), file.scene.signed_distance(p), 1e-15);
    }
}

// The demo's camera is the D435's depth stream (≈ 385 px at 640×480), and its noise at 0.5, 1 and
// 2 m is σ = z²·σ_subpixel/(f·B) with that f within 10 % (measured on a flat wall, quantisation
// off; the edge artefacts do nothing on a wall). With the colour camera's 615 px the measured σ
// would be 1.6× the formula's: the check tells the two apart.
TEST(DemoScene, NoiseMatchesTheStereoFormulaWithTheDepthCamerasFocalLength) {
  const SceneSpec spec = demo::paper_scene_spec();
  EXPECT_NEAR(spec.K.fx, 385.0, 10.0);
  EXPECT_EQ(spec.K.fx, spec.K.fy);
  D435NoiseParams params = spec.d435;
  params.quantisation_m = 0;
  for (float z : {0.5f, 1.0f, 2.0f}) {
    DepthImage clean;
    clean.width = spec.K.width;
    clean.height = spec.K.height;
    clean.depth_m.assign(size_t(clean.width) * size_t(clean.height), z);
    const DepthImage noisy = apply_d435_noise(clean, spec.K.fx, params, 0);
    double sum = 0, sum2 = 0;
    int n = 0;
    for (size_t i = 0; i < noisy.depth_m.size(); ++i) {
      if (noisy.depth_m[i] == 0) continue;
      const double e = double(noisy.depth_m[i]) - double(z);
      sum += e;
      sum2 += e * e;
      ++n;
    }
    const double sd = std::sqrt((sum2 - sum * sum / n) / (n - 1));
    const double formula = double(z) * z * params.subpixel / (spec.K.fx * params.baseline_m);
    EXPECT_NEAR(sd, formula, 0.10 * formula) << "z = " << z;
    const double colour = double(z) * z * params.subpixel / (615.0 * params.baseline_m);
    EXPECT_GT(std::abs(sd - colour), 0.10 * colour) << "z = " << z;
  }
  EXPECT_GT(spec.d435.flying_pixel_probability, 0.0);
  EXPECT_GT(spec.d435.shadow_edge_probability, 0.0);
}

TEST(DemoScene, ControlPointsHaveTheStatedDistancesInsideTheUsableBand) {
  const SceneSpec spec = demo::paper_scene_spec();
  const auto points = demo::paper_control_points();
  ASSERT_EQ(points.size(), 4u);
  const double expected_m[] = {0.05, 0.03, 0.015, 0.015};
  const Eigen::Vector3d expected_dir[] = {Eigen::Vector3d::UnitZ(), -Eigen::Vector3d::UnitY(), Eigen::Vector3d::UnitZ(),
                                          Eigen::Vector3d(0, -1, 1).normalized()};
  // n = 3, s = 2 at 512³: the neighbourhood reaches h·s·β = 2 voxels either side.
  const double reach_m = 2.0 * demo::kVolumeSize_m / double(demo::kPaperResolution);
  for (size_t p = 0; p < points.size(); ++p) {
    EXPECT_EQ(points[p].number, int(p) + 1);
    const double d = spec.scene.signed_distance(points[p].p_W);
    EXPECT_NEAR(d, expected_m[p], 1e-12) << points[p].label;
    EXPECT_GT(spec.scene.sdf_gradient(points[p].p_W).dot(expected_dir[p]), 1.0 - 1e-12) << points[p].label;
    EXPECT_GT(d, reach_m);
    EXPECT_LT(d + reach_m, demo::kTruncation_m);
  }
  // Position 1 is far from the cylinder: the table is its nearest surface by a wide margin.
  Cylinder cylinder = std::get<Cylinder>(spec.scene.solids()[1]);
  EXPECT_GT(signed_distance(cylinder, points[0].p_W), 3 * expected_m[0]);
}

TEST(DemoScene, TheCylinderAxisRunsThroughVoxelCentres) {
  for (const int64_t n : {64, 96, 128, 512}) {
    const VolumeConfig c =
        VolumeConfig::cube(n, demo::kVolumeSize_m, demo::kTruncation_m, demo::volume_min_corner_W(n));
    for (int a = 0; a < 2; ++a) {
      const double cells = (0.0 - c.min_corner_m[a]) / c.voxel_size_m;  // voxel index of x = 0 (y = 0)
      EXPECT_NEAR(cells - std::floor(cells), 0.5, 1e-6) << n;
    }
    // The volume still holds the whole scene: x, y ∈ [−0.6, 0.6) and z ∈ [−0.3, 0.9).
    EXPECT_LE(c.min_corner_m.x(), -0.6);
    EXPECT_GT(c.min_corner_m.x() + c.voxel_size_m * double(n), 0.59);
    EXPECT_EQ(c.min_corner_m.z(), -0.3);
  }
}

TEST(DemoScene, StatusTextNamesTheBits) {
  ForceResult r;
  EXPECT_EQ(demo::status_text(r), "none");
  r.status = force_status::kOk;
  r.filled = 1;
  EXPECT_EQ(demo::status_text(r), "ok|filled");
  r.status = force_status::kOk | force_status::kInsideObject;
  r.filled = 0;
  EXPECT_EQ(demo::status_text(r), "inside");
  r.status = force_status::kZeroGradient;
  EXPECT_EQ(demo::status_text(r), "flat");
  r.status = force_status::kInsufficientlyObserved;
  EXPECT_EQ(demo::status_text(r), "unobserved");
  const auto c = demo::compare_forces(Eigen::Vector3d(0, 0, 2), Eigen::Vector3d(0, 3, 3));
  EXPECT_NEAR(c.cosine, std::sqrt(0.5), 1e-12);
  EXPECT_NEAR(c.norm_diff, 2 - std::sqrt(18.0), 1e-12);
  EXPECT_TRUE(std::isnan(demo::compare_forces(Eigen::Vector3d::Zero(), Eigen::Vector3d::UnitX()).cosine));
}

class DemoPipeline : public testing::VulkanTest {};

// render → TUM dataset on disk → fuse every scheme → force query: with noise off, position 1
// (5 cm above the open table) gets the table normal with cosine ≥ 0.99 for every scheme.
TEST_F(DemoPipeline, RecoversTheTableNormalAtPositionOneForEverySchemeWithoutNoise) {
  Scratch scratch;
  const SceneSpec spec = demo::paper_scene_spec();
  const std::vector<size_t> poses{0, 5, 10, 15, 20, 25, 29};
  std::vector<DepthImage> depth;
  std::vector<std::pair<double, Eigen::Matrix4d>> stamped;
  for (size_t pose : poses) {
    depth.push_back(render_depth(spec.scene, spec.K, spec.T_W_C[pose], spec.min_depth_m, spec.max_depth_m));
    stamped.emplace_back(spec.timestamps_s[pose], spec.T_W_C[pose]);
  }
  const auto dir = scratch.path() / "dataset";
  write_tum_dataset(dir, CameraInfo{spec.K, 1000.0, spec.min_depth_m, spec.max_depth_m}, stamped, depth);
  const TumDataset dataset = load_tum_dataset(dir);
  ASSERT_EQ(dataset.frames.size(), poses.size());
  std::vector<DepthImage> loaded;
  for (const auto& f : dataset.frames)
    loaded.push_back(load_depth_png(f.depth_path, dataset.camera.depth_scale, &dataset.camera.K));

  const Eigen::Vector3d p1_W = demo::paper_control_points()[0].p_W;
  const IntegrationParams params{*dataset.camera.min_depth_m, *dataset.camera.max_depth_m};
  for (const demo::SchemeSpec& scheme : demo::paper_schemes()) {
    if (scheme.noise_free) continue;  // the twin is average merging, covered above
    VolumeConfig config =
        VolumeConfig::cube(96, demo::kVolumeSize_m, demo::kTruncation_m, demo::volume_min_corner_W(96));
    config.merge = scheme.merge;
    config.exp_n = scheme.exp_n;
    TsdfVolume volume(*engine, config);
    ProjectiveIntegrator integrator(*engine, volume);
    for (size_t f = 0; f < loaded.size(); ++f) {
      integrator.integrate(volume, loaded[f], dataset.camera.K, dataset.frames[f].T_W_C, params);
    }
    ForceQuery query(*engine, volume, ForceQueryOptions{ForceBackend::kDevice});
    const std::vector<Eigen::Vector3d> points{p1_W};
    const ForceResult r = query.compute(points, ForceParams{})[0];
    ASSERT_TRUE(r.status & force_status::kOk) << scheme.name << ": " << demo::status_text(r);
    EXPECT_FALSE(r.status & force_status::kInsideObject) << scheme.name;
    const double cosine = r.force_W.normalized().dot(Eigen::Vector3d::UnitZ());
    EXPECT_GE(cosine, 0.99) << scheme.name << ": F = " << r.force_W.transpose();
    // The distance is read from a projective TSDF (larger than the Euclidean 5 cm off the normal).
    EXPECT_GT(r.distance_m, 0.04) << scheme.name;
    EXPECT_LT(r.distance_m, demo::kTruncation_m) << scheme.name;
  }
}

// Every saved dataset rebuilds its volume: fusing dataset/ (and dataset_twin/) as `forcefield fuse`
// does — load_tum_dataset, the depth as stored, the poses as written — gives each written volume bit
// for bit.
TEST_F(DemoPipeline, SavedDatasetsRebuildTheirVolumesBitForBit) {
  Scratch scratch;
  demo::DemoOptions options;
  options.out_dir = scratch.path() / "demo";
  options.resolution = 48;
  options.frames = 5;
  options.seeds = 1;
  options.write_volumes = true;
  options.show_progress = false;
  const demo::DemoResult result = demo::run_demo(*engine, options);
  for (const demo::SchemeSpec& scheme : demo::paper_schemes()) {
    const std::string& slug = scheme.slug;
    const VolumeFile saved = read_volume_dir(options.out_dir / "volumes" / slug);
    const TumDataset dataset = load_tum_dataset(options.out_dir / (scheme.noise_free ? "dataset_twin" : "dataset"));
    ASSERT_EQ(dataset.frames.size(), 5u);
    TsdfVolume volume(*engine, saved.config);
    ProjectiveIntegrator integrator(*engine, volume);
    const IntegrationParams params{*dataset.camera.min_depth_m, *dataset.camera.max_depth_m};
    for (const auto& f : dataset.frames) {
      integrator.integrate(volume, load_depth_png(f.depth_path, dataset.camera.depth_scale, &dataset.camera.K),
                           dataset.camera.K, f.T_W_C, params);
    }
    const VolumeData rebuilt = volume.read_all();
    ASSERT_EQ(rebuilt.tsdf_m.size(), saved.data.tsdf_m.size()) << slug;
    int64_t differing = 0;
    for (size_t v = 0; v < rebuilt.tsdf_m.size(); ++v) {
      differing += rebuilt.tsdf_m[v] != saved.data.tsdf_m[v] || rebuilt.weight[v] != saved.data.weight[v];
    }
    EXPECT_EQ(differing, 0) << slug << ": the saved dataset does not rebuild the saved volume";
  }
  // The twin's dataset keeps 0.1 mm, the noisy one the D435's 1 mm.
  EXPECT_EQ(load_camera_info(options.out_dir / "dataset_twin" / "camera.json").depth_scale, demo::kTwinDepthScale);
  EXPECT_EQ(load_camera_info(options.out_dir / "dataset" / "camera.json").depth_scale, demo::kNoisyDepthScale);
  EXPECT_EQ(result.study.seeds, 1);
}

// --paper-literal sets every reading at once: the force preset, and eq. 3 and eq. 5 in every volume.
TEST_F(DemoPipeline, PaperLiteralRunUsesTheLiteralReadings) {
  Scratch scratch;
  demo::DemoOptions options;
  options.out_dir = scratch.path() / "demo";
  options.resolution = 32;
  options.frames = 3;
  options.seeds = 1;
  options.set_paper_literal();
  options.write_volumes = true;
  options.show_progress = false;
  demo::DemoResult result = demo::run_demo(*engine, options);
  demo::write_outputs(result, options);
  EXPECT_TRUE(result.paper_literal);
  const ForceParams literal = paper_literal(ForceParams{});
  EXPECT_EQ(result.force.distance, literal.distance);
  EXPECT_EQ(result.force.clamp, literal.clamp);
  EXPECT_EQ(result.force.fill, literal.fill);
  EXPECT_EQ(result.force.truncated_as_unobserved, literal.truncated_as_unobserved);
  EXPECT_EQ(result.force.inside, literal.inside);
  EXPECT_EQ(result.force.wrench_mean, literal.wrench_mean);
  const VolumeFile exp3 = read_volume_dir(options.out_dir / "volumes" / "exp_n3");
  EXPECT_EQ(exp3.config.exp_weight, ExpWeightReading::kAsPrinted);
  EXPECT_TRUE(exp3.config.first_weight_one);
  std::ifstream md_file(options.out_dir / "report.md");
  const std::string md((std::istreambuf_iterator<char>(md_file)), std::istreambuf_iterator<char>());
  EXPECT_NE(md.find("**Paper-literal run**"), std::string::npos);
}

// The --quick demo, called as a library as `forcefield demo` calls it (the experiment, then the
// writers): every output file exists and is well formed.
TEST_F(DemoPipeline, QuickDemoWritesEveryOutput) {
  Scratch scratch;
  demo::DemoOptions options;
  options.out_dir = scratch.path() / "demo";
  options.quick = true;
  options.write_volumes = true;  // opt-in (--volumes), even with --quick
  options.show_progress = false;
  demo::DemoResult result = demo::run_demo(*engine, options);
  demo::write_outputs(result, options);
  EXPECT_EQ(result.resolution, demo::kQuickResolution);
  EXPECT_EQ(result.frames, demo::kQuickFrames);
  ASSERT_EQ(result.schemes.size(), 8u);
  ASSERT_EQ(result.points.size(), 4u);

  for (const char* name : {"results.csv", "report.md", "fig_slices.png", "fig_forces.png", "fig_study.png", "study.csv",
                           "study_points.csv", "dataset/camera.json", "dataset/depth.txt", "dataset/groundtruth.txt",
                           "dataset_twin/camera.json"}) {
    EXPECT_TRUE(std::filesystem::is_regular_file(options.out_dir / name)) << name;
  }
  for (const auto& s : result.schemes) {
    for (const char* file : {"tsdf.npy", "weight.npy", "volume.json"}) {
      EXPECT_TRUE(std::filesystem::is_regular_file(options.out_dir / "volumes" / s.spec.slug / file))
          << s.spec.slug << "/" << file;
    }
  }
  for (const char* png : {"fig_slices.png", "fig_forces.png", "fig_study.png"}) {
    const cv::Mat image = cv::imread((options.out_dir / png).string(), cv::IMREAD_COLOR);
    ASSERT_FALSE(image.empty()) << png;
    EXPECT_GT(image.cols, 800) << png;
    EXPECT_GT(image.rows, 400) << png;
  }
  // results.csv: a header, 4 analytic rows, 4 rows per volume and a grid row per noisy scheme, all
  // with the same column count.
  std::ifstream csv(options.out_dir / "results.csv");
  std::string line;
  std::vector<std::string> lines;
  while (std::getline(csv, line)) lines.push_back(line);
  ASSERT_EQ(lines.size(), 1u + 4u + 8u * 4u + 7u);
  const auto columns = std::count(lines[0].begin(), lines[0].end(), ',');
  for (const auto& l : lines) EXPECT_EQ(std::count(l.begin(), l.end(), ','), columns) << l;
  // report.md: the tables and the verdicts.
  std::ifstream md_file(options.out_dir / "report.md");
  const std::string md((std::istreambuf_iterator<char>(md_file)), std::istreambuf_iterator<char>());
  for (const char* heading :
       {"## Settings", "## TSDF accuracy per scheme", "### Position 4", "## The study", "## Findings",
        "### Claims this experiment decides", "### Findings the method implies in advance",
        "exp merging with n = 3 performs best on average", "minimum merging is the most sensitive",
        "wrongly places position 4", "Position history"}) {
    EXPECT_NE(md.find(heading), std::string::npos) << heading;
  }
  // The findings: 11 statements, each with one of the three verdicts; the implied ones flagged.
  const std::vector<demo::Finding> findings = demo::compare_with_paper(result);
  ASSERT_EQ(findings.size(), 11u);
  int implied = 0;
  for (const auto& f : findings) {
    EXPECT_TRUE(f.verdict == demo::kReproduced || f.verdict == demo::kNotReproduced || f.verdict == demo::kNotDecidable)
        << f.claim << ": " << f.verdict;
    implied += f.implied;
  }
  EXPECT_EQ(implied, 4);
  // The study: the quick seeds, every noisy scheme, every point checked in every volume (the twin,
  // 7 noise-free and 7 × seeds noisy), and position 3 as it stands fails the band-validity check
  // (cells at μ: rays through them pass over the rim).
  const demo::StudyResult& st = result.study;
  EXPECT_EQ(st.seeds, demo::kQuickSeeds);
  ASSERT_EQ(st.schemes.size(), 7u);
  ASSERT_EQ(st.points.size(), st.validity.size());
  for (const auto& v : st.validity) EXPECT_EQ(v.volumes_checked, 1 + 7 + 7 * demo::kQuickSeeds);
  ASSERT_EQ(st.points[2].label, "P3");
  EXPECT_FALSE(st.validity[2].valid);
  EXPECT_GT(st.validity[2].max_cells_at_mu, 0);
  EXPECT_GT(demo::valid_point_count(st), 20);
  // Seed 1 of the study is the main run's noise: the box volume's forces at the paper's positions
  // are the full volume's (the same voxel grid; the centres agree to float rounding).
  for (size_t s = 0; s < st.schemes.size(); ++s) {
    const demo::SchemeOutcome& full = result.schemes[s];
    ASSERT_EQ(full.spec.name, st.schemes[s].name);
    for (size_t p = 0; p < 4; ++p) {
      const demo::ForceComparison c = demo::compare_forces(full.points[p].force.force_W, result.analytic_force_W[p]);
      if (std::isnan(c.cosine)) continue;
      EXPECT_NEAR(st.schemes[s].cos_analytic[p][0], c.cosine, 1e-4) << full.spec.name << " P" << p + 1;
      EXPECT_NEAR(st.schemes[s].norm_diff_analytic[p][0], c.norm_diff, 1e-2) << full.spec.name << " P" << p + 1;
    }
  }
  // The numbers are sane: errors finite and below μ, the GPU matches the CPU reference.
  for (const auto& s : result.schemes) {
    EXPECT_TRUE(std::isfinite(s.mae_band_m)) << s.spec.name;
    EXPECT_LT(s.mae_band_m, demo::kTruncation_m) << s.spec.name;
    EXPECT_GT(s.observed_band_fraction, 0.05) << s.spec.name;
    EXPECT_EQ(s.spec.noise_free, std::isnan(s.noise_sensitivity_m)) << s.spec.name;
  }
  // The noise-free box lies on the full volume's voxel grid: average merging in it reproduces the
  // twin (average merging, noise-free, full volume) at every control point.
  const demo::SchemeOutcome& average = result.schemes.front();
  const demo::SchemeOutcome& twin = result.schemes.back();
  ASSERT_EQ(average.spec.name, "average");
  ASSERT_TRUE(twin.spec.noise_free);
  ASSERT_EQ(average.noise_free_forces.size(), 4u);
  for (size_t p = 0; p < 4; ++p) {
    const auto c = demo::compare_forces(average.noise_free_forces[p].force_W, twin.points[p].force.force_W);
    EXPECT_GT(c.cosine, 0.999) << "position " << p + 1 << ": " << average.noise_free_forces[p].force_W.transpose()
                               << " vs " << twin.points[p].force.force_W.transpose();
    EXPECT_LT(std::abs(c.norm_diff), 0.05) << "position " << p + 1;
  }
  EXPECT_EQ(result.cpu_check_points, 8 * 4);
  EXPECT_EQ(result.cpu_check_status_mismatches, 0);
  EXPECT_LT(result.cpu_check_max_force_diff, 1e-2);
  EXPECT_LT(result.cpu_check_max_distance_diff_m, 1e-4);
}

}  // namespace
}  // namespace forcefield
