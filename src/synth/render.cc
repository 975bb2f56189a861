#include "synth/render.h"

#include <algorithm>
#include <cmath>

#include "synth/init_dsm.h"
#include "util/error.h"
#include "util/quantile.h"
#include "util/rng.h"

namespace satsplat::synth {

DatedSurface StampCars(const Scene& scene, std::uint64_t seed, double cars_per_hectare) {
  DatedSurface s{scene.height, scene.albedo};
  const Heightfield& h = scene.height;
  Rng rng(seed);
  const double area_ha = (h.nx() * h.cell()) * (h.ny() * h.cell()) / 1e4;
  const int count = int(std::lround(cars_per_hectare * area_ha));
  constexpr double kCarLength = 4.5, kCarWidth = 1.8, kCarHeight = 1.5;  // metres
  for (int c = 0, attempts = 0; c < count && attempts < 20 * count; ++attempts) {
    const int ix = int(rng.Integer(0, h.nx() - 1)), iy = int(rng.Integer(0, h.ny() - 1));
    const std::size_t i = std::size_t(iy) * h.nx() + ix;
    if (scene.kind[i] != SurfaceKind::kRoad) continue;
    // Align with the road: the direction along which the road extends further.
    int run_x = 0, run_y = 0;
    for (int k = 1; k < 20 && ix + k < h.nx() && scene.kind[i + k] != SurfaceKind::kGround; ++k) ++run_x;
    for (int k = 1; k < 20 && iy + k < h.ny() && scene.kind[i + std::size_t(k) * h.nx()] != SurfaceKind::kGround;
         ++k)
      ++run_y;
    const bool along_x = run_x >= run_y;
    const double lx = along_x ? kCarLength : kCarWidth, ly = along_x ? kCarWidth : kCarLength;
    const Eigen::Vector3f colour =
        rng.Uniform(0, 1) < 0.4 ? Eigen::Vector3f(0.85f, 0.85f, 0.85f)
                                : Eigen::Vector3f(float(rng.Uniform(0.05, 0.7)), float(rng.Uniform(0.05, 0.5)),
                                                  float(rng.Uniform(0.05, 0.5)));
    const int nxc = int(std::lround(lx / h.cell())), nyc = int(std::lround(ly / h.cell()));
    const float ground = h.at(ix, iy);
    for (int dy = 0; dy < nyc && iy + dy < h.ny(); ++dy) {
      for (int dx = 0; dx < nxc && ix + dx < h.nx(); ++dx) {
        const std::size_t j = std::size_t(iy + dy) * h.nx() + ix + dx;
        if (scene.kind[j] == SurfaceKind::kGround) continue;
        s.height.at(ix + dx, iy + dy) = ground + float(kCarHeight);
        s.albedo[j] = colour;
      }
    }
    ++c;
  }
  s.height.Finalize();
  return s;
}

Eigen::Vector3f SurfaceAlbedo(const Scene& scene, const DatedSurface& surface, const Heightfield::Hit& hit,
                              double winter) {
  if (hit.cell < 0) {
    // Beyond the modelled scene (seen by oblique views only): textured grass on the outside plane.
    const double cell = scene.height.cell();
    const float n = HashNoise(scene.seed, std::int64_t(std::floor(hit.point.x() / cell)),
                              std::int64_t(std::floor(hit.point.y() / cell)), 7);
    return Eigen::Vector3f(0.20f, 0.30f, 0.13f) * (0.88f + 0.25f * n);
  }
  const std::size_t c = std::size_t(hit.cell);
  const SurfaceKind kind = scene.kind[c];
  if (hit.wall) {
    const std::int32_t b = scene.building[c];
    if (b < 0) return surface.albedo[c] * 0.8f;  // side of a tree, a car or a terrain step
    const Building& bld = scene.buildings[std::size_t(b)];
    // Storeys of 3 m with a band of windows, bays of 2.5 m.
    const double z = hit.point.z() - bld.base_height;
    const bool window = std::fmod(z, 3.0) > 1.0 && std::fmod(z, 3.0) < 2.2 &&
                        std::fmod(std::abs(hit.point.x() + hit.point.y()), 2.5) < 1.4;
    return bld.wall_albedo * (window ? 0.45f : 1.0f);
  }
  Eigen::Vector3f a = surface.albedo[c];
  if (kind == SurfaceKind::kTree || kind == SurfaceKind::kGround) {
    // Seasonal vegetation: leaves and grass turn brown in winter (grass at half strength).
    const float w = float(winter) * (kind == SurfaceKind::kTree ? 0.7f : 0.35f);
    const Eigen::Vector3f brown(0.26f, 0.21f, 0.13f);
    a = (1 - w) * a + w * brown * (a.sum() / 0.45f);
  }
  return a;
}

RenderedView RenderView(const Scene& scene, const DatedSurface& surface, const SatelliteCamera& cam,
                        const ViewConditions& cond) {
  RenderedView out;
  out.rgb = io::Image(cam.width, cam.height, 3);
  out.lit.assign(std::size_t(cam.width) * cam.height, 0.0f);
  out.range_m.assign(std::size_t(cam.width) * cam.height, 0.0f);
  const int n = std::max(1, cond.samples_per_axis);
  const double top = double(surface.height.max_height()) + 1.0;
  const double floor_z = double(surface.height.min_height());
  const Eigen::Vector3d centre_ray = cam.RayDirection(0.5 * Eigen::Vector2d(cam.width - 1, cam.height - 1));
  // The range of the point where the central ray crosses the floor: subtracted so that float keeps mm.
  const double range_ref = (floor_z - cam.centre.z()) / centre_ray.z();
#pragma omp parallel for schedule(dynamic, 4)
  for (int row = 0; row < cam.height; ++row) {
    for (int col = 0; col < cam.width; ++col) {
      Eigen::Vector3d sum = Eigen::Vector3d::Zero();
      double lit_sum = 0, range_sum = 0;
      for (int sy = 0; sy < n; ++sy) {
        for (int sx = 0; sx < n; ++sx) {
          const Eigen::Vector2d px(col - 0.5 + (sx + 0.5) / n, row - 0.5 + (sy + 0.5) / n);
          const Eigen::Vector3d d = cam.RayDirection(px);
          const Eigen::Vector3d o = cam.centre + (top - cam.centre.z()) / d.z() * d;
          const auto hit = surface.height.Intersect(o, d);
          if (!hit) {
            range_sum += (floor_z - cam.centre.z()) / d.z() - range_ref;
            continue;
          }
          range_sum += (hit->point - cam.centre).norm() - range_ref;
          const double lit = surface.height.Occluded(hit->point, cond.sun_dir_in_tile) ? 0.0 : 1.0;
          const Eigen::Vector3d a = SurfaceAlbedo(scene, surface, *hit, cond.winter).cast<double>();
          const Eigen::Vector3d corrected = cond.gain.cwiseProduct(a) + cond.bias;
          sum += corrected * (lit + cond.ambient * (1 - lit));
          lit_sum += lit;
        }
      }
      const double inv = 1.0 / (n * n);
      const std::size_t p = std::size_t(row) * cam.width + col;
      out.lit[p] = float(lit_sum * inv);
      out.range_m[p] = float(range_sum * inv);
      for (int b = 0; b < 3; ++b) {
        // Gaussian sensor noise from two hashed uniforms (Box-Muller), the same for any thread count.
        const double u1 = std::max(1e-12, double(HashNoise(cond.noise_seed, col, row, 2 * b)));
        const double u2 = HashNoise(cond.noise_seed, col, row, 2 * b + 1);
        const double g = std::sqrt(-2 * std::log(u1)) * std::cos(2 * M_PI * u2);
        const double dn = 255.0 * sum[b] * inv + cond.noise_dn * g;
        out.rgb.at(b, row, col) = float(std::clamp(std::round(dn), 0.0, 255.0));
      }
    }
  }
  return out;
}

io::Image SimulateMonoDepth(const std::vector<float>& range_m, int width, int height, std::uint64_t seed,
                            const MonoDepthOptions& o) {
  SATSPLAT_CHECK(range_m.size() == std::size_t(width) * std::size_t(height), "range map is not {}x{}", width,
                 height);
  std::vector<float> blurred = BlurBand(range_m, width, height, o.blur_px);
  std::vector<float> sorted = blurred;
  const double span = std::max(1e-3, QuantileInPlace(sorted, 0.99) - QuantileInPlace(sorted, 0.01));
  Rng rng(seed);
  const double scale = std::exp(rng.Uniform(std::log(kMonoDepthScaleMin), std::log(kMonoDepthScaleMax)));
  const double offset = rng.Uniform(-kMonoDepthOffsetMaxM, kMonoDepthOffsetMaxM);
  const double tilt_x = rng.Uniform(-1, 1) * o.tilt_fraction * span,
               tilt_y = rng.Uniform(-1, 1) * o.tilt_fraction * span;
  const double bowl = rng.Uniform(-1, 1) * o.bowl_fraction * span;
  io::Image out(width, height, 1);
  for (int r = 0; r < height; ++r)
    for (int c = 0; c < width; ++c) {
      const double u = (c - 0.5 * (width - 1)) / (0.5 * std::max(1, width - 1));
      const double v = (r - 0.5 * (height - 1)) / (0.5 * std::max(1, height - 1));
      const double biased =
          blurred[std::size_t(r) * width + c] + tilt_x * u + tilt_y * v + 0.5 * bowl * (u * u + v * v);
      out.at(0, r, c) = float(offset + scale * (biased + rng.Normal(0, o.noise_fraction * span)));
    }
  return out;
}

}  // namespace satsplat::synth
