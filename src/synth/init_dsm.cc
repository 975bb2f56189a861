#include "synth/init_dsm.h"

#include <algorithm>
#include <cmath>

#include "synth/scene.h"
#include "util/rng.h"

namespace satsplat::synth {
namespace {

float Bilinear(const std::vector<float>& v, int w, int h, double x, double y) {
  x = std::clamp(x, 0.0, w - 1.0);
  y = std::clamp(y, 0.0, h - 1.0);
  const int x0 = std::min(int(x), w - 2 < 0 ? 0 : w - 2), y0 = std::min(int(y), h - 2 < 0 ? 0 : h - 2);
  const int x1 = std::min(x0 + 1, w - 1), y1 = std::min(y0 + 1, h - 1);
  const float fx = float(x - x0), fy = float(y - y0);
  auto at = [&](int xx, int yy) { return v[std::size_t(yy) * w + xx]; };
  return (1 - fy) * ((1 - fx) * at(x0, y0) + fx * at(x1, y0)) + fy * ((1 - fx) * at(x0, y1) + fx * at(x1, y1));
}

}  // namespace

std::vector<float> BlurBand(const std::vector<float>& in, int w, int h, double sigma) {
  if (sigma <= 0) return in;
  const int r = int(std::ceil(3 * sigma));
  std::vector<float> k(std::size_t(2 * r + 1));
  float ks = 0;
  for (int i = -r; i <= r; ++i) ks += k[std::size_t(i + r)] = float(std::exp(-0.5 * i * i / (sigma * sigma)));
  for (auto& v : k) v /= ks;
  std::vector<float> tmp(in.size()), out(in.size());
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      float s = 0;
      for (int i = -r; i <= r; ++i)
        s += k[std::size_t(i + r)] * in[std::size_t(y) * w + std::clamp(x + i, 0, w - 1)];
      tmp[std::size_t(y) * w + x] = s;
    }
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      float s = 0;
      for (int i = -r; i <= r; ++i)
        s += k[std::size_t(i + r)] * tmp[std::size_t(std::clamp(y + i, 0, h - 1)) * w + x];
      out[std::size_t(y) * w + x] = s;
    }
  return out;
}

io::Image DegradeDsm(const io::Image& truth, const io::Image& cls, double gsd, std::uint64_t seed,
                     const InitDsmOptions& o) {
  const int w = truth.width, h = truth.height;
  const std::size_t n = std::size_t(w) * h;
  std::vector<float> z(truth.plane(0), truth.plane(0) + n);
  const bool have_cls = cls.width == w && cls.height == h;
  // Trees: lower canopies, pulled towards the ground around them.
  if (have_cls) {
    const std::vector<float> smooth = BlurBand(z, w, h, 2.0);
    for (std::size_t i = 0; i < n; ++i) {
      if (cls.data[i] == 5) z[i] = float(o.tree_shrink * z[i] + (1 - o.tree_shrink) * smooth[i]);
    }
  }
  // Smeared facades: heights leak towards one side with a slope (occluded strips interpolated by the matcher).
  {
    const double az = o.smear_azimuth_deg * M_PI / 180;
    const double ux = std::sin(az), uy = -std::cos(az);  // image axes: x east, y south
    const int steps = int(std::ceil(o.smear_length_m / gsd));
    std::vector<float> smeared = z;
    for (int y = 0; y < h; ++y)
      for (int x = 0; x < w; ++x) {
        float best = z[std::size_t(y) * w + x];
        for (int k = 1; k <= steps; ++k) {
          const int sx = int(std::lround(x - k * ux)), sy = int(std::lround(y - k * uy));
          if (sx < 0 || sy < 0 || sx >= w || sy >= h) break;
          best = std::max(best, float(z[std::size_t(sy) * w + sx] - o.smear_slope * k * gsd));
        }
        smeared[std::size_t(y) * w + x] = best;
      }
    z = std::move(smeared);
  }
  // Rounded edges, then the horizontal bias.
  z = BlurBand(z, w, h, o.edge_blur_px);
  std::vector<float> shifted(n);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x)
      shifted[std::size_t(y) * w + x] = Bilinear(z, w, h, x - o.bias_xy_px, y - o.bias_xy_px);
  // Noise: correlated (blurred white noise rescaled) plus white.
  Rng rng(seed);
  std::vector<float> noise(n);
  for (auto& v : noise) v = float(rng.Normal(0, 1));
  std::vector<float> corr = BlurBand(noise, w, h, 3.0);
  double var = 0;
  for (float v : corr) var += double(v) * v / double(n);
  const float scale = var > 0 ? float(o.noise_correlated_m / std::sqrt(var)) : 0.0f;
  io::Image out(w, h, 1);
  for (std::size_t i = 0; i < n; ++i) {
    out.data[i] = shifted[i] + scale * corr[i] + float(o.bias_z_m + rng.Normal(0, o.noise_white_m));
  }
  // Holes: blobs of nodata until the requested fraction is reached.
  const std::size_t target = std::size_t(o.hole_fraction * double(n));
  std::size_t holes = 0;
  while (holes < target) {
    const int cx = int(rng.Integer(0, w - 1)), cy = int(rng.Integer(0, h - 1));
    const double r = rng.Uniform(1.5, 5.0);
    for (int y = std::max(0, int(cy - r)); y <= std::min(h - 1, int(cy + r)); ++y)
      for (int x = std::max(0, int(cx - r)); x <= std::min(w - 1, int(cx + r)); ++x) {
        const std::size_t i = std::size_t(y) * w + x;
        if ((x - cx) * (x - cx) + (y - cy) * (y - cy) <= r * r && out.data[i] != kDsmNodata) {
          out.data[i] = kDsmNodata;
          ++holes;
        }
      }
  }
  return out;
}

}  // namespace satsplat::synth
