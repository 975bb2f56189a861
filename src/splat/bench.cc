#include "splat/bench.h"

#include <omp.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <random>
#include <stdexcept>
#include <string>

#include "splat/backend.h"
#include "splat/rasterizer.h"

namespace satsplat::splat {

namespace {

// City layout (documented in bench.h): one building per this many square metres, footprints and heights.
constexpr double kAreaPerBuildingM2 = 1500.0;
constexpr double kBuildingSideMinM = 10.0, kBuildingSideMaxM = 40.0;
constexpr double kBuildingHeightMinM = 6.0, kBuildingHeightMaxM = 30.0;
constexpr double kWallFraction = 0.2;
// Surfel size relative to the mean spacing of the horizontal surfels (overlapping, like a trained model).
constexpr double kScaleOverSpacing = 0.75;
// Camera: off-nadir tilt (tan of about 10 deg split over both axes) and in-plane rotation.
constexpr double kTiltX = 0.16, kTiltY = 0.08, kRotationRad = 0.05;

struct Building {
  double x0, y0, x1, y1, top;
};

double Ground(double x, double y) { return 1.5 * std::sin(x / 37.0) * std::cos(y / 23.0); }

double Surface(const std::vector<Building>& bs, double x, double y, const Building** hit) {
  double z = Ground(x, y);
  *hit = nullptr;
  for (const Building& b : bs) {
    if (x >= b.x0 && x <= b.x1 && y >= b.y0 && y <= b.y1 && b.top > z) {
      z = b.top;
      *hit = &b;
    }
  }
  return z;
}

Eigen::Vector4f QuatFromColumns(const Eigen::Vector3d& tu, const Eigen::Vector3d& tv) {
  Eigen::Matrix3d R;
  R.col(0) = tu.normalized();
  R.col(1) = (tv - tv.dot(R.col(0)) * R.col(0)).normalized();
  R.col(2) = R.col(0).cross(R.col(1));
  const Eigen::Quaterniond q(R);
  return Eigen::Vector4f(static_cast<float>(q.w()), static_cast<float>(q.x()), static_cast<float>(q.y()),
                         static_cast<float>(q.z()));
}

double Seconds(std::chrono::steady_clock::duration d) { return std::chrono::duration<double>(d).count(); }

double Median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v.empty() ? 0.0 : v[v.size() / 2];
}

}  // namespace

CityScene MakeCityScene(int surfel_count, int width, int height, std::uint64_t seed) {
  if (surfel_count <= 0 || width <= 0 || height <= 0) {
    throw std::invalid_argument("splat::MakeCityScene: surfel count and image size must be positive");
  }
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> uni(0.0, 1.0);
  auto range = [&](double lo, double hi) { return lo + (hi - lo) * uni(rng); };
  const double ex = width * kBenchGsdM, ey = height * kBenchGsdM;  // extent in metres
  const double hx = 0.5 * ex * 1.05, hy = 0.5 * ey * 1.05;         // sample slightly beyond the view

  std::vector<Building> buildings(static_cast<std::size_t>(std::max(1.0, ex * ey / kAreaPerBuildingM2)));
  for (Building& b : buildings) {
    const double cx = range(-hx, hx), cy = range(-hy, hy);
    const double sx = range(kBuildingSideMinM, kBuildingSideMaxM),
                 sy = range(kBuildingSideMinM, kBuildingSideMaxM);
    b = {cx - sx / 2, cy - sy / 2, cx + sx / 2, cy + sy / 2, range(kBuildingHeightMinM, kBuildingHeightMaxM)};
  }
  const int n_wall = static_cast<int>(kWallFraction * surfel_count);
  const int n_flat = surfel_count - n_wall;
  const double spacing = std::sqrt(4.0 * hx * hy / n_flat);
  const double scale = kScaleOverSpacing * spacing;

  CityScene scene;
  Surfels<float>& s = scene.surfels;
  s.Resize(surfel_count, 3);
  for (int i = 0; i < n_flat; ++i) {
    const double x = range(-hx, hx), y = range(-hy, hy);
    const Building* hit = nullptr;
    const double z = Surface(buildings, x, y, &hit);
    // Ground follows the undulation's slope; roofs are flat; both get a small random tilt.
    const double e = 0.5;
    const Eigen::Vector3d tu(2 * e, 0, hit ? 0.0 : Ground(x + e, y) - Ground(x - e, y));
    const Eigen::Vector3d tv(0, 2 * e, hit ? 0.0 : Ground(x, y + e) - Ground(x, y - e));
    const double tilt = 0.05;
    s.means_in_tile.row(i) << static_cast<float>(x), static_cast<float>(y), static_cast<float>(z);
    s.quats.row(i) = QuatFromColumns(tu + Eigen::Vector3d(0, 0, tilt * range(-1, 1)),
                                     tv + Eigen::Vector3d(0, 0, tilt * range(-1, 1)))
                         .transpose();
    s.log_scales(i, 0) = static_cast<float>(std::log(scale * range(0.7, 1.3)));
    s.log_scales(i, 1) = static_cast<float>(std::log(scale * range(0.7, 1.3)));
    s.opacity_logits[i] = static_cast<float>(range(1.0, 4.0));
    const double grey = hit ? range(0.4, 0.8) : range(0.15, 0.4);
    s.features.row(i) << static_cast<float>(grey), static_cast<float>(grey * range(0.9, 1.2)),
        static_cast<float>(grey * range(0.8, 1.0));
  }
  for (int i = n_flat; i < surfel_count; ++i) {
    const Building& b =
        buildings[static_cast<std::size_t>(uni(rng) * static_cast<double>(buildings.size())) % buildings.size()];
    const int side = static_cast<int>(uni(rng) * 4.0) % 4;
    const double t = uni(rng);
    double x = 0, y = 0;
    Eigen::Vector3d along;
    switch (side) {
      case 0:
        x = b.x0 + t * (b.x1 - b.x0);
        y = b.y0;
        along = Eigen::Vector3d::UnitX();
        break;
      case 1:
        x = b.x0 + t * (b.x1 - b.x0);
        y = b.y1;
        along = Eigen::Vector3d::UnitX();
        break;
      case 2:
        x = b.x0;
        y = b.y0 + t * (b.y1 - b.y0);
        along = Eigen::Vector3d::UnitY();
        break;
      default:
        x = b.x1;
        y = b.y0 + t * (b.y1 - b.y0);
        along = Eigen::Vector3d::UnitY();
        break;
    }
    const double z = Ground(x, y) + uni(rng) * (b.top - Ground(x, y));
    s.means_in_tile.row(i) << static_cast<float>(x), static_cast<float>(y), static_cast<float>(z);
    s.quats.row(i) = QuatFromColumns(along, Eigen::Vector3d::UnitZ()).transpose();
    s.log_scales(i, 0) = static_cast<float>(std::log(scale * range(0.7, 1.3)));
    s.log_scales(i, 1) = static_cast<float>(std::log(scale * range(0.7, 1.3)));
    s.opacity_logits[i] = static_cast<float>(range(1.0, 4.0));
    const double grey = range(0.3, 0.6);
    s.features.row(i) << static_cast<float>(grey), static_cast<float>(grey), static_cast<float>(grey);
  }
  AffineCamera& cam = scene.camera;
  const double c = std::cos(kRotationRad) / kBenchGsdM, sn = std::sin(kRotationRad) / kBenchGsdM;
  cam.W << c, sn, kTiltX / kBenchGsdM, sn, -c, kTiltY / kBenchGsdM;
  cam.b = Eigen::Vector2d(0.5 * (width - 1), 0.5 * (height - 1));
  cam.width = width;
  cam.height = height;
  return scene;
}

RasterBenchReport RunRasterBenchmark(const RasterBenchOptions& options) {
  if (options.repeats < 1) throw std::invalid_argument("splat::RunRasterBenchmark: repeats must be >= 1");
  using Clock = std::chrono::steady_clock;
  RasterBenchReport report;
  report.threads = omp_get_max_threads();
  RenderOptions ro;
  ro.features = ro.depth = ro.alpha = true;
  ro.depth_measure = DepthMeasure::kAltitude;
  ro.backend = options.backend;
  if (options.backend != nullptr) report.backend = options.backend->name();
  RenderOptions cpu = ro;  // the pair and entry counts, which a device backend does not report
  cpu.backend = nullptr;
  double dense_pair_rate = 0.0;  // surfel x pixel products per second of the dense reference

  for (const RasterWorkloadSpec& spec : options.workloads) {
    const CityScene scene = MakeCityScene(spec.surfels, spec.width, spec.height, options.seed);
    RasterWorkloadResult r;
    r.surfels = spec.surfels;
    r.width = spec.width;
    r.height = spec.height;
    // Output gradients as a loss on all three outputs would give them (fixed, smooth patterns).
    OutputGrads<float> og;
    og.features = Image<float>(3, spec.height, spec.width);
    og.depth = Image<float>(1, spec.height, spec.width);
    og.alpha = Image<float>(1, spec.height, spec.width);
    for (std::size_t k = 0; k < og.features.data.size(); ++k)
      og.features.data[k] = 1e-3f * static_cast<float>(std::sin(0.01 * static_cast<double>(k)));
    for (std::size_t k = 0; k < og.depth.data.size(); ++k) {
      og.depth.data[k] = 1e-4f * static_cast<float>(std::cos(0.013 * static_cast<double>(k)));
      og.alpha.data[k] = 1e-3f;
    }
    RenderState<float> st;
    RenderGrads<float> g;
    Render(scene.surfels, scene.camera, ro, &st);  // warm-up
    RenderBackward(scene.surfels, scene.camera, ro, st, og, &g);
    std::vector<double> fwd, total, setup, raster, bwd;
    for (int k = 0; k < options.repeats; ++k) {
      const auto t0 = Clock::now();
      Render(scene.surfels, scene.camera, ro, &st);
      fwd.push_back(Seconds(Clock::now() - t0));
    }
    for (int k = 0; k < options.repeats; ++k) {
      const auto t0 = Clock::now();
      Render(scene.surfels, scene.camera, ro, &st);
      const auto t1 = Clock::now();
      RenderBackward(scene.surfels, scene.camera, ro, st, og, &g);
      const auto t2 = Clock::now();
      total.push_back(Seconds(t2 - t0));
      bwd.push_back(Seconds(t2 - t1));
      setup.push_back(st.setup_seconds);
      raster.push_back(st.raster_seconds);
    }
    if (options.backend != nullptr && options.backend->on_device()) {
      RenderCpu(scene.surfels, scene.camera, cpu, &st);
      setup.assign(1, 0.0);  // the device's split is not measured
      raster.assign(1, 0.0);
    }
    r.pairs = st.pairs_evaluated;
    r.tile_entries = static_cast<std::int64_t>(st.entries.size());
    r.fwd_ms = 1e3 * Median(fwd);
    r.fwd_bwd_ms = 1e3 * Median(total);
    r.setup_ms = 1e3 * Median(setup);
    r.raster_fwd_ms = 1e3 * Median(raster);
    r.bwd_ms = 1e3 * Median(bwd);
    r.pairs_per_s = static_cast<double>(r.pairs) / Median(fwd);
    r.gflops = static_cast<double>(r.pairs) * report.flops_per_pair / Median(total) * 1e-9;
    const double products = static_cast<double>(spec.surfels) * spec.width * spec.height;
    if (options.run_dense) {
      if (products <= kDenseMaxPairs) {
        const Surfels<double> sd = scene.surfels.Cast<double>();
        const auto t0 = Clock::now();
        RenderDense(sd, scene.camera, ro);
        const double dense_s = Seconds(Clock::now() - t0);
        dense_pair_rate = products / dense_s;
        r.dense_ms = 1e3 * dense_s;
      } else {
        if (dense_pair_rate == 0.0) {
          // Measure the rate on a small city first.
          const CityScene small = MakeCityScene(1000, 64, 64, options.seed);
          const Surfels<double> sd = small.surfels.Cast<double>();
          const auto t0 = Clock::now();
          RenderDense(sd, small.camera, ro);
          dense_pair_rate = 1000.0 * 64 * 64 / Seconds(Clock::now() - t0);
        }
        r.dense_ms = 1e3 * products / dense_pair_rate;
        r.dense_extrapolated = true;
      }
      r.speedup_vs_dense = r.dense_ms / r.fwd_ms;
    }
    report.workloads.push_back(r);
  }
  return report;
}

}  // namespace satsplat::splat
