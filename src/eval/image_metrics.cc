#include "eval/image_metrics.h"

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <array>
#include <cmath>
#include <complex>
#include <limits>
#include <numeric>

#include "util/error.h"

namespace satsplat::eval {
namespace {

using Complex = std::complex<double>;
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr double kPi = 3.14159265358979323846;
// Burt & Adelson's 5-tap binomial low-pass of the CW-SSIM pyramid, radius 2.
constexpr std::array<double, 5> kBinomial5{1.0 / 16, 4.0 / 16, 6.0 / 16, 4.0 / 16, 1.0 / 16};
constexpr int kBinomialRadius = 2;

void CheckPair(const io::Image& pred, const io::Image& ref, const PixelMask& valid) {
  if (pred.width != ref.width || pred.height != ref.height || pred.bands != ref.bands) {
    Fail("image sizes differ: prediction {} x {} x {}, reference {} x {} x {}", pred.width, pred.height,
         pred.bands, ref.width, ref.height, ref.bands);
  }
  if (pred.width <= 0 || pred.height <= 0 || pred.bands <= 0) Fail("empty image");
  if (!valid.empty() && valid.size() != static_cast<std::size_t>(pred.width) * pred.height) {
    Fail("the validity mask has {} pixels for a {} x {} image", valid.size(), pred.width, pred.height);
  }
}

bool IsValid(const PixelMask& valid, std::size_t i) { return valid.empty() || valid[i] != 0; }

// Mask (w * h, 1 = valid) of the pixels whose (2 r + 1)^2 neighbourhood lies inside the image and on valid
// pixels; an empty `valid` means all valid. Integral image of the invalid count.
PixelMask ErodeSquare(const PixelMask& valid, int w, int h, int r) {
  std::vector<std::int64_t> bad(static_cast<std::size_t>(w + 1) * (h + 1), 0);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      const std::size_t i = static_cast<std::size_t>(y) * w + x;
      bad[static_cast<std::size_t>(y + 1) * (w + 1) + x + 1] =
          (IsValid(valid, i) ? 0 : 1) + bad[static_cast<std::size_t>(y) * (w + 1) + x + 1] +
          bad[static_cast<std::size_t>(y + 1) * (w + 1) + x] - bad[static_cast<std::size_t>(y) * (w + 1) + x];
    }
  PixelMask out(static_cast<std::size_t>(w) * h, 0);
  for (int y = r; y < h - r; ++y)
    for (int x = r; x < w - r; ++x) {
      const int x0 = x - r, x1 = x + r + 1, y0 = y - r, y1 = y + r + 1;
      const std::int64_t n =
          bad[static_cast<std::size_t>(y1) * (w + 1) + x1] - bad[static_cast<std::size_t>(y0) * (w + 1) + x1] -
          bad[static_cast<std::size_t>(y1) * (w + 1) + x0] + bad[static_cast<std::size_t>(y0) * (w + 1) + x0];
      out[static_cast<std::size_t>(y) * w + x] = n == 0 ? 1 : 0;
    }
  return out;
}

// Separable correlation of a w x h plane with kx along rows and ky along columns, edges clamped (the callers
// only read pixels whose support lies inside). T is double or Complex; K the kernel value type.
template <typename T, typename KX, typename KY>
std::vector<decltype(T{} * KX{} * KY{})> Separable(const std::vector<T>& in, int w, int h,
                                                   const std::vector<KX>& kx, const std::vector<KY>& ky) {
  using R = decltype(T{} * KX{} * KY{});
  const int rx = static_cast<int>(kx.size() / 2), ry = static_cast<int>(ky.size() / 2);
  std::vector<decltype(T{} * KX{})> tmp(in.size());
  for (int y = 0; y < h; ++y) {
    const T* row = in.data() + static_cast<std::size_t>(y) * w;
    for (int x = 0; x < w; ++x) {
      decltype(T{} * KX{}) s{};
      for (int t = -rx; t <= rx; ++t) s += row[std::clamp(x + t, 0, w - 1)] * kx[static_cast<std::size_t>(t + rx)];
      tmp[static_cast<std::size_t>(y) * w + x] = s;
    }
  }
  std::vector<R> out(in.size());
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      R s{};
      for (int t = -ry; t <= ry; ++t)
        s += tmp[static_cast<std::size_t>(std::clamp(y + t, 0, h - 1)) * w + x] *
             ky[static_cast<std::size_t>(t + ry)];
      out[static_cast<std::size_t>(y) * w + x] = s;
    }
  return out;
}

std::vector<double> GaussianKernel(int radius, double sigma) {
  std::vector<double> k(static_cast<std::size_t>(2 * radius + 1));
  for (int t = -radius; t <= radius; ++t)
    k[static_cast<std::size_t>(t + radius)] = std::exp(-0.5 * t * t / (sigma * sigma));
  const double sum = std::accumulate(k.begin(), k.end(), 0.0);
  for (double& v : k) v /= sum;
  return k;
}

// One channel as doubles, invalid pixels 0 (so that NaN nodata never spreads through the filters).
std::vector<double> Plane(const io::Image& img, int band, const PixelMask& valid) {
  const std::size_t n = static_cast<std::size_t>(img.width) * img.height;
  std::vector<double> p(n);
  const float* src = img.plane(band);
  for (std::size_t i = 0; i < n; ++i) p[i] = IsValid(valid, i) ? static_cast<double>(src[i]) : 0.0;
  return p;
}

double SsimValue(double mx, double my, double sxx, double syy, double sxy, double c1, double c2) {
  return ((2 * mx * my + c1) * (2 * sxy + c2)) / ((mx * mx + my * my + c1) * (sxx + syy + c2));
}

// One level of the CW-SSIM pyramid: a plane and its mask.
struct Level {
  int w = 0, h = 0;
  std::vector<double> x, y;  // prediction, reference
  PixelMask valid;           // w * h
};

Level Downsample(const Level& in) {
  const std::vector<double> k(kBinomial5.begin(), kBinomial5.end());
  const std::vector<double> bx = Separable(in.x, in.w, in.h, k, k);
  const std::vector<double> by = Separable(in.y, in.w, in.h, k, k);
  const PixelMask ok = ErodeSquare(in.valid, in.w, in.h, kBinomialRadius);
  Level out;
  out.w = (in.w + 1) / 2;
  out.h = (in.h + 1) / 2;
  const std::size_t n = static_cast<std::size_t>(out.w) * out.h;
  out.x.resize(n);
  out.y.resize(n);
  out.valid.resize(n);
  for (int r = 0; r < out.h; ++r)
    for (int c = 0; c < out.w; ++c) {
      const std::size_t src = static_cast<std::size_t>(2 * r) * in.w + 2 * c;
      const std::size_t dst = static_cast<std::size_t>(r) * out.w + c;
      out.valid[dst] = ok[src];
      out.x[dst] = ok[src] ? bx[src] : 0.0;
      out.y[dst] = ok[src] ? by[src] : 0.0;
    }
  return out;
}

// Mean over a (2 r + 1)^2 box by integral images, at the pixels of `where`; T double or Complex.
template <typename T>
std::vector<T> BoxMean(const std::vector<T>& in, int w, int h, int r, const PixelMask& where) {
  std::vector<T> s(static_cast<std::size_t>(w + 1) * (h + 1), T{});
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x)
      s[static_cast<std::size_t>(y + 1) * (w + 1) + x + 1] =
          in[static_cast<std::size_t>(y) * w + x] + s[static_cast<std::size_t>(y) * (w + 1) + x + 1] +
          s[static_cast<std::size_t>(y + 1) * (w + 1) + x] - s[static_cast<std::size_t>(y) * (w + 1) + x];
  const double area = static_cast<double>((2 * r + 1) * (2 * r + 1));
  std::vector<T> out(in.size(), T{});
  for (int y = r; y < h - r; ++y)
    for (int x = r; x < w - r; ++x) {
      if (!where[static_cast<std::size_t>(y) * w + x]) continue;
      const int x0 = x - r, x1 = x + r + 1, y0 = y - r, y1 = y + r + 1;
      out[static_cast<std::size_t>(y) * w + x] =
          (s[static_cast<std::size_t>(y1) * (w + 1) + x1] - s[static_cast<std::size_t>(y0) * (w + 1) + x1] -
           s[static_cast<std::size_t>(y1) * (w + 1) + x0] + s[static_cast<std::size_t>(y0) * (w + 1) + x0]) /
          area;
    }
  return out;
}

// Sum of the CW-SSIM band means of one level and the number of bands with a valid window: the plain version,
// complex filters applied by the generic separable correlation.
// What one pyramid level of one channel adds: the sum of its bands' mean indices and their count, and the sums
// over its bands of the mean coefficient energy |c|^2 of pred and of ref over the scored coefficients.
struct LevelScore {
  double index_sum = 0;
  int bands = 0;
  double energy_pred = 0, energy_ref = 0;
};

void CwSsimLevelReference(const Level& level, const CwSsimOptions& o, LevelScore* score) {
  const double sigma = o.sigma_times_frequency / o.frequency;
  const int radius = static_cast<int>(std::ceil(kCwSsimKernelRadiusSigmas * sigma));
  const int half_window = o.window / 2;
  const PixelMask where = ErodeSquare(level.valid, level.w, level.h, radius + half_window);
  const std::int64_t count = std::count(where.begin(), where.end(), 1);
  if (count == 0) return;
  const std::vector<double> g = GaussianKernel(radius, sigma);
  const std::vector<double> blur_x = Separable(level.x, level.w, level.h, g, g);
  const std::vector<double> blur_y = Separable(level.y, level.w, level.h, g, g);
  for (int k = 0; k < o.orientations; ++k) {
    const double theta = kPi * k / o.orientations;
    const double u = 2 * kPi * o.frequency * std::cos(theta), v = 2 * kPi * o.frequency * std::sin(theta);
    std::vector<Complex> hx(g.size()), hy(g.size());
    Complex dc_x{}, dc_y{};
    for (int t = -radius; t <= radius; ++t) {
      const std::size_t i = static_cast<std::size_t>(t + radius);
      hx[i] = g[i] * std::polar(1.0, u * t);
      hy[i] = g[i] * std::polar(1.0, v * t);
      dc_x += hx[i];
      dc_y += hy[i];
    }
    // The Gabor filter minus its DC response times the envelope: zero mean, so flat areas give 0.
    const Complex dc = dc_x * dc_y;
    std::vector<Complex> cx = Separable(level.x, level.w, level.h, hx, hy);
    std::vector<Complex> cy = Separable(level.y, level.w, level.h, hx, hy);
    std::vector<Complex> corr(cx.size());
    std::vector<double> energy(cx.size());
    for (std::size_t i = 0; i < cx.size(); ++i) {
      cx[i] -= dc * blur_x[i];
      cy[i] -= dc * blur_y[i];
      corr[i] = cx[i] * std::conj(cy[i]);
      energy[i] = std::norm(cx[i]) + std::norm(cy[i]);
    }
    const std::vector<Complex> corr_mean = BoxMean(corr, level.w, level.h, half_window, where);
    const std::vector<double> energy_mean = BoxMean(energy, level.w, level.h, half_window, where);
    double sum = 0, ex = 0, ey = 0;
    for (std::size_t i = 0; i < where.size(); ++i)
      if (where[i]) {
        sum += (2 * std::abs(corr_mean[i]) + o.k) / (energy_mean[i] + o.k);
        ex += std::norm(cx[i]);
        ey += std::norm(cy[i]);
      }
    score->index_sum += sum / static_cast<double>(count);
    score->energy_pred += ex / static_cast<double>(count);
    score->energy_ref += ey / static_cast<double>(count);
    ++score->bands;
  }
}

// The fast version of CwSsimLevelReference: planes padded once (edges replicated, as the clamped reference),
// the symmetric envelope folded (g(t) e^{iut} x(c + t) + g(t) e^{-iut} x(c - t) = g(t) [cos(ut) (x+ + x-) +
// i sin(ut) (x+ - x-)]), real and imaginary parts in separate arrays so the inner loops vectorise, and the
// orientations in parallel (each band's mean is kept apart and summed in order: the result does not depend on
// the number of threads).
struct ComplexPlane {
  std::vector<double> re, im;
};

// (w + 2 p) x (h + 2 p) copy of a w x h plane with replicated edges.
std::vector<double> PadReplicate(const std::vector<double>& in, int w, int h, int p) {
  const int pw = w + 2 * p;
  std::vector<double> out(static_cast<std::size_t>(pw) * (h + 2 * p));
  for (int r = 0; r < h + 2 * p; ++r) {
    const double* src = in.data() + static_cast<std::size_t>(std::clamp(r - p, 0, h - 1)) * w;
    double* dst = out.data() + static_cast<std::size_t>(r) * pw;
    for (int c = 0; c < pw; ++c) dst[c] = src[std::clamp(c - p, 0, w - 1)];
  }
  return out;
}

// Row pass on a padded real plane: out(r, c) = sum_t g(t) e^{i u t} x(r, c + t) for every padded row r and the
// w unpadded columns; out is w x (h + 2 p).
ComplexPlane RowPass(const std::vector<double>& padded, int w, int h, int p, const std::vector<double>& gc,
                     const std::vector<double>& gs) {
  const int pw = w + 2 * p, rows = h + 2 * p, radius = static_cast<int>(gc.size()) - 1;
  ComplexPlane out;
  out.re.assign(static_cast<std::size_t>(w) * rows, 0.0);
  out.im.assign(static_cast<std::size_t>(w) * rows, 0.0);
  for (int r = 0; r < rows; ++r) {
    const double* x = padded.data() + static_cast<std::size_t>(r) * pw + p;
    double* re = out.re.data() + static_cast<std::size_t>(r) * w;
    double* im = out.im.data() + static_cast<std::size_t>(r) * w;
    for (int c = 0; c < w; ++c) re[c] = gc[0] * x[c];
    for (int t = 1; t <= radius; ++t) {
      const double a = gc[static_cast<std::size_t>(t)], b = gs[static_cast<std::size_t>(t)];
      for (int c = 0; c < w; ++c) {
        re[c] += a * (x[c + t] + x[c - t]);
        im[c] += b * (x[c + t] - x[c - t]);
      }
    }
  }
  return out;
}

// Column pass of a row-passed plane (w x (h + 2 p)): out(r, c) = sum_t g(t) e^{i v t} z(r + t, c); w x h.
ComplexPlane ColumnPass(const ComplexPlane& z, int w, int h, int p, const std::vector<double>& gc,
                        const std::vector<double>& gs) {
  const int radius = static_cast<int>(gc.size()) - 1;
  ComplexPlane out;
  out.re.assign(static_cast<std::size_t>(w) * h, 0.0);
  out.im.assign(static_cast<std::size_t>(w) * h, 0.0);
  for (int r = 0; r < h; ++r) {
    double* re = out.re.data() + static_cast<std::size_t>(r) * w;
    double* im = out.im.data() + static_cast<std::size_t>(r) * w;
    const std::size_t mid = static_cast<std::size_t>(r + p) * w;
    for (int c = 0; c < w; ++c) {
      re[c] = gc[0] * z.re[mid + c];
      im[c] = gc[0] * z.im[mid + c];
    }
    for (int t = 1; t <= radius; ++t) {
      const double a = gc[static_cast<std::size_t>(t)], b = gs[static_cast<std::size_t>(t)];
      const double* pr = z.re.data() + mid + static_cast<std::size_t>(t) * w;
      const double* pi = z.im.data() + mid + static_cast<std::size_t>(t) * w;
      const double* mr = z.re.data() + mid - static_cast<std::size_t>(t) * w;
      const double* mi = z.im.data() + mid - static_cast<std::size_t>(t) * w;
      for (int c = 0; c < w; ++c) {
        // g [cos (z+ + z-) + i sin (z+ - z-)]
        re[c] += a * (pr[c] + mr[c]) - b * (pi[c] - mi[c]);
        im[c] += a * (pi[c] + mi[c]) + b * (pr[c] - mr[c]);
      }
    }
  }
  return out;
}

// gc(t) = g(t) cos(k t), gs(t) = g(t) sin(k t) for t = 0..radius.
void FoldedKernel(const std::vector<double>& g, int radius, double k, std::vector<double>* gc,
                  std::vector<double>* gs) {
  gc->resize(static_cast<std::size_t>(radius) + 1);
  gs->resize(static_cast<std::size_t>(radius) + 1);
  for (int t = 0; t <= radius; ++t) {
    (*gc)[static_cast<std::size_t>(t)] = g[static_cast<std::size_t>(t + radius)] * std::cos(k * t);
    (*gs)[static_cast<std::size_t>(t)] = g[static_cast<std::size_t>(t + radius)] * std::sin(k * t);
  }
}

void CwSsimLevelFast(const Level& level, const CwSsimOptions& o, LevelScore* score) {
  const double sigma = o.sigma_times_frequency / o.frequency;
  const int radius = static_cast<int>(std::ceil(kCwSsimKernelRadiusSigmas * sigma));
  const int half_window = o.window / 2;
  const int w = level.w, h = level.h;
  const PixelMask where = ErodeSquare(level.valid, w, h, radius + half_window);
  const std::int64_t count = std::count(where.begin(), where.end(), 1);
  if (count == 0) return;
  const std::vector<double> g = GaussianKernel(radius, sigma);
  const std::vector<double> px = PadReplicate(level.x, w, h, radius), py = PadReplicate(level.y, w, h, radius);
  std::vector<double> g0, zero;
  FoldedKernel(g, radius, 0.0, &g0, &zero);
  const std::vector<double> blur_x = ColumnPass(RowPass(px, w, h, radius, g0, zero), w, h, radius, g0, zero).re;
  const std::vector<double> blur_y = ColumnPass(RowPass(py, w, h, radius, g0, zero), w, h, radius, g0, zero).re;
  std::vector<double> band_mean(static_cast<std::size_t>(o.orientations), 0.0);
  std::vector<double> band_ex(band_mean.size(), 0.0), band_ey(band_mean.size(), 0.0);
#pragma omp parallel for schedule(dynamic)
  for (int k = 0; k < o.orientations; ++k) {
    const double theta = kPi * k / o.orientations;
    const double u = 2 * kPi * o.frequency * std::cos(theta), v = 2 * kPi * o.frequency * std::sin(theta);
    std::vector<double> ucos, usin, vcos, vsin;
    FoldedKernel(g, radius, u, &ucos, &usin);
    FoldedKernel(g, radius, v, &vcos, &vsin);
    // The DC response (sum_t g e^{iut}) (sum_t g e^{ivt}) is real: the sine sums cancel.
    double dc_x = ucos[0], dc_y = vcos[0];
    for (int t = 1; t <= radius; ++t) {
      dc_x += 2 * ucos[static_cast<std::size_t>(t)];
      dc_y += 2 * vcos[static_cast<std::size_t>(t)];
    }
    const double dc = dc_x * dc_y;
    const ComplexPlane cx = ColumnPass(RowPass(px, w, h, radius, ucos, usin), w, h, radius, vcos, vsin);
    const ComplexPlane cy = ColumnPass(RowPass(py, w, h, radius, ucos, usin), w, h, radius, vcos, vsin);
    const std::size_t n = cx.re.size();
    std::vector<double> corr_re(n), corr_im(n), energy(n);
    for (std::size_t i = 0; i < n; ++i) {
      const double ar = cx.re[i] - dc * blur_x[i], ai = cx.im[i];
      const double br = cy.re[i] - dc * blur_y[i], bi = cy.im[i];
      corr_re[i] = ar * br + ai * bi;  // a conj(b)
      corr_im[i] = ai * br - ar * bi;
      energy[i] = ar * ar + ai * ai + br * br + bi * bi;
    }
    const std::vector<double> mr = BoxMean(corr_re, w, h, half_window, where);
    const std::vector<double> mi = BoxMean(corr_im, w, h, half_window, where);
    const std::vector<double> me = BoxMean(energy, w, h, half_window, where);
    double sum = 0, ex = 0, ey = 0;
    for (std::size_t i = 0; i < n; ++i)
      if (where[i]) {
        sum += (2 * std::sqrt(mr[i] * mr[i] + mi[i] * mi[i]) + o.k) / (me[i] + o.k);
        const double ar = cx.re[i] - dc * blur_x[i], ai = cx.im[i];
        const double br = cy.re[i] - dc * blur_y[i], bi = cy.im[i];
        ex += ar * ar + ai * ai;
        ey += br * br + bi * bi;
      }
    band_mean[static_cast<std::size_t>(k)] = sum / static_cast<double>(count);
    band_ex[static_cast<std::size_t>(k)] = ex / static_cast<double>(count);
    band_ey[static_cast<std::size_t>(k)] = ey / static_cast<double>(count);
  }
  for (std::size_t k = 0; k < band_mean.size(); ++k) {  // in orientation order: the same sums on any threads
    score->index_sum += band_mean[k];
    score->energy_pred += band_ex[k];
    score->energy_ref += band_ey[k];
  }
  score->bands += o.orientations;
}

using CwSsimLevelFn = void (*)(const Level&, const CwSsimOptions&, LevelScore*);

// The index over every level and channel; with `levels`, also each level's index (over its bands, then the
// channels) and energy ratio (pred's summed energies over ref's), NaN for a level too small for one window.
double CwSsimPyramid(const io::Image& pred, const io::Image& ref, const PixelMask& valid,
                     const CwSsimOptions& options, CwSsimLevelFn score_level,
                     std::vector<CwSsimLevelScore>* levels = nullptr) {
  CheckPair(pred, ref, valid);
  options.Check();
  std::vector<double> level_index(static_cast<std::size_t>(options.levels), 0.0),
      level_ex(level_index.size(), 0.0), level_ey(level_index.size(), 0.0);
  std::vector<int> level_channels(level_index.size(), 0);
  double channel_sum = 0;
  for (int b = 0; b < pred.bands; ++b) {
    Level level;
    level.w = pred.width;
    level.h = pred.height;
    level.x = Plane(pred, b, valid);
    level.y = Plane(ref, b, valid);
    level.valid = valid.empty() ? PixelMask(static_cast<std::size_t>(level.w) * level.h, 1) : valid;
    double band_sum = 0;
    int bands = 0;
    for (int l = 0; l < options.levels; ++l) {
      if (l > 0) level = Downsample(level);
      LevelScore score;
      score_level(level, options, &score);
      band_sum += score.index_sum;
      bands += score.bands;
      if (score.bands > 0) {
        const std::size_t li = static_cast<std::size_t>(l);
        level_index[li] += score.index_sum / score.bands;
        level_ex[li] += score.energy_pred;
        level_ey[li] += score.energy_ref;
        ++level_channels[li];
      }
    }
    if (bands == 0) return kNaN;
    channel_sum += band_sum / bands;
  }
  if (levels != nullptr) {
    levels->assign(level_index.size(), CwSsimLevelScore{});
    for (std::size_t l = 0; l < level_index.size(); ++l) {
      if (level_channels[l] == 0) continue;
      (*levels)[l].index = level_index[l] / level_channels[l];
      (*levels)[l].energy_ratio = level_ey[l] > 0 ? level_ex[l] / level_ey[l] : kNaN;
    }
  }
  return channel_sum / pred.bands;
}

}  // namespace

double Psnr(const io::Image& pred, const io::Image& ref, const PixelMask& valid, double peak) {
  CheckPair(pred, ref, valid);
  SATSPLAT_CHECK(peak > 0, "the PSNR peak must be positive, got {}", peak);
  const std::size_t n = static_cast<std::size_t>(pred.width) * pred.height;
  double sse = 0;
  std::int64_t count = 0;
  for (int b = 0; b < pred.bands; ++b) {
    const float* p = pred.plane(b);
    const float* r = ref.plane(b);
    for (std::size_t i = 0; i < n; ++i) {
      if (!IsValid(valid, i)) continue;
      const double d = static_cast<double>(p[i]) - static_cast<double>(r[i]);
      sse += d * d;
      ++count;
    }
  }
  if (count == 0) Fail("no valid pixel to score");
  const double mse = sse / static_cast<double>(count);
  if (mse == 0) return std::numeric_limits<double>::infinity();
  return 10.0 * std::log10(peak * peak / mse);
}

io::Image MatchHistograms(const io::Image& pred, const io::Image& ref, const PixelMask& valid) {
  CheckPair(pred, ref, valid);
  io::Image out = pred;
  const std::size_t n = static_cast<std::size_t>(pred.width) * pred.height;
  std::vector<std::size_t> index;
  std::vector<float> ref_sorted;
  for (int b = 0; b < pred.bands; ++b) {
    const float* p = pred.plane(b);
    const float* r = ref.plane(b);
    index.clear();
    ref_sorted.clear();
    for (std::size_t i = 0; i < n; ++i) {
      if (!IsValid(valid, i)) continue;
      if (!std::isfinite(p[i]) || !std::isfinite(r[i]))
        Fail("a valid pixel is not finite (band {}, pixel {})", b, i);
      index.push_back(i);
      ref_sorted.push_back(r[i]);
    }
    if (index.empty()) Fail("no valid pixel to match");
    std::sort(ref_sorted.begin(), ref_sorted.end());
    std::sort(index.begin(), index.end(), [p](std::size_t a, std::size_t c) { return p[a] < p[c]; });
    const std::int64_t np = static_cast<std::int64_t>(index.size());
    const std::int64_t nr = static_cast<std::int64_t>(ref_sorted.size());
    float* o = out.plane(b);
    for (std::int64_t start = 0; start < np;) {
      std::int64_t end = start + 1;  // [start, end): one run of equal pred values
      while (end < np && p[index[static_cast<std::size_t>(end)]] == p[index[static_cast<std::size_t>(start)]])
        ++end;
      const std::int64_t target = (end * nr + np - 1) / np - 1;  // ceil(c n_ref / n_pred) - 1 with c = end
      const float value = ref_sorted[static_cast<std::size_t>(target)];
      for (std::int64_t k = start; k < end; ++k) o[index[static_cast<std::size_t>(k)]] = value;
      start = end;
    }
  }
  return out;
}

double PsnrAfterHistogramMatching(const io::Image& pred, const io::Image& ref, const PixelMask& valid,
                                  double peak) {
  return Psnr(MatchHistograms(pred, ref, valid), ref, valid, peak);
}

void SsimOptions::Check() const {
  if (!(data_range > 0)) Fail("SSIM data range must be positive, got {}", data_range);
  if (window_radius < 1) Fail("SSIM window radius must be at least 1, got {}", window_radius);
  if (!(sigma_px > 0)) Fail("SSIM sigma must be positive, got {}", sigma_px);
  if (!(k1 > 0) || !(k2 > 0)) Fail("SSIM K1 and K2 must be positive, got {} and {}", k1, k2);
}

double Ssim(const io::Image& pred, const io::Image& ref, const PixelMask& valid, const SsimOptions& options) {
  CheckPair(pred, ref, valid);
  options.Check();
  const int w = pred.width, h = pred.height;
  const PixelMask where = ErodeSquare(valid, w, h, options.window_radius);
  const std::int64_t count = std::count(where.begin(), where.end(), 1);
  if (count == 0) return kNaN;
  const std::vector<double> g = GaussianKernel(options.window_radius, options.sigma_px);
  const double c1 = std::pow(options.k1 * options.data_range, 2),
               c2 = std::pow(options.k2 * options.data_range, 2);
  double channel_sum = 0;
  for (int b = 0; b < pred.bands; ++b) {
    const std::vector<double> x = Plane(pred, b, valid), y = Plane(ref, b, valid);
    std::vector<double> xx(x.size()), yy(x.size()), xy(x.size());
    for (std::size_t i = 0; i < x.size(); ++i) {
      xx[i] = x[i] * x[i];
      yy[i] = y[i] * y[i];
      xy[i] = x[i] * y[i];
    }
    const std::vector<double> mx = Separable(x, w, h, g, g), my = Separable(y, w, h, g, g);
    const std::vector<double> mxx = Separable(xx, w, h, g, g), myy = Separable(yy, w, h, g, g);
    const std::vector<double> mxy = Separable(xy, w, h, g, g);
    double sum = 0;
    for (std::size_t i = 0; i < where.size(); ++i) {
      if (!where[i]) continue;
      sum +=
          SsimValue(mx[i], my[i], mxx[i] - mx[i] * mx[i], myy[i] - my[i] * my[i], mxy[i] - mx[i] * my[i], c1, c2);
    }
    channel_sum += sum / static_cast<double>(count);
  }
  return channel_sum / pred.bands;
}

double SsimReference(const io::Image& pred, const io::Image& ref, const PixelMask& valid,
                     const SsimOptions& options) {
  CheckPair(pred, ref, valid);
  options.Check();
  const int w = pred.width, h = pred.height, r = options.window_radius;
  const double c1 = std::pow(options.k1 * options.data_range, 2),
               c2 = std::pow(options.k2 * options.data_range, 2);
  // The 2-D window of ssim_index.m: fspecial('gaussian', 11, 1.5), normalised to sum 1.
  std::vector<double> win(static_cast<std::size_t>((2 * r + 1) * (2 * r + 1)));
  double wsum = 0;
  for (int dy = -r; dy <= r; ++dy)
    for (int dx = -r; dx <= r; ++dx) {
      const double v = std::exp(-(dx * dx + dy * dy) / (2 * options.sigma_px * options.sigma_px));
      win[static_cast<std::size_t>((dy + r) * (2 * r + 1) + dx + r)] = v;
      wsum += v;
    }
  for (double& v : win) v /= wsum;
  double channel_sum = 0;
  std::int64_t count = 0;
  for (int b = 0; b < pred.bands; ++b) {
    double sum = 0;
    count = 0;
    for (int cy = r; cy < h - r; ++cy)
      for (int cx = r; cx < w - r; ++cx) {
        bool ok = true;
        for (int dy = -r; dy <= r && ok; ++dy)
          for (int dx = -r; dx <= r && ok; ++dx)
            ok = IsValid(valid, static_cast<std::size_t>(cy + dy) * w + cx + dx);
        if (!ok) continue;
        double mx = 0, my = 0;
        for (int dy = -r; dy <= r; ++dy)
          for (int dx = -r; dx <= r; ++dx) {
            const double wt = win[static_cast<std::size_t>((dy + r) * (2 * r + 1) + dx + r)];
            mx += wt * pred.at(b, cy + dy, cx + dx);
            my += wt * ref.at(b, cy + dy, cx + dx);
          }
        double sxx = 0, syy = 0, sxy = 0;
        for (int dy = -r; dy <= r; ++dy)
          for (int dx = -r; dx <= r; ++dx) {
            const double wt = win[static_cast<std::size_t>((dy + r) * (2 * r + 1) + dx + r)];
            const double a = pred.at(b, cy + dy, cx + dx) - mx, c = ref.at(b, cy + dy, cx + dx) - my;
            sxx += wt * a * a;
            syy += wt * c * c;
            sxy += wt * a * c;
          }
        sum += SsimValue(mx, my, sxx, syy, sxy, c1, c2);
        ++count;
      }
    if (count == 0) return kNaN;
    channel_sum += sum / static_cast<double>(count);
  }
  return channel_sum / pred.bands;
}

void CwSsimOptions::Check() const {
  if (levels < 1) Fail("CW-SSIM needs at least one level, got {}", levels);
  if (orientations < 1) Fail("CW-SSIM needs at least one orientation, got {}", orientations);
  if (!(frequency > 0 && frequency < 0.5))
    Fail("CW-SSIM frequency must be in (0, 0.5) cycles/px, got {}", frequency);
  if (!(sigma_times_frequency > 0))
    Fail("CW-SSIM sigma * frequency must be positive, got {}", sigma_times_frequency);
  if (window < 1 || window % 2 == 0) Fail("CW-SSIM window must be odd and positive, got {}", window);
  if (!(k > 0)) Fail("CW-SSIM K must be positive, got {}", k);
}

double CwSsim(const io::Image& pred, const io::Image& ref, const PixelMask& valid, const CwSsimOptions& options) {
  return CwSsimPyramid(pred, ref, valid, options, CwSsimLevelFast);
}

double CwSsimReference(const io::Image& pred, const io::Image& ref, const PixelMask& valid,
                       const CwSsimOptions& options) {
  return CwSsimPyramid(pred, ref, valid, options, CwSsimLevelReference);
}

std::vector<CwSsimLevelScore> CwSsimLevels(const io::Image& pred, const io::Image& ref, const PixelMask& valid,
                                           const CwSsimOptions& options) {
  std::vector<CwSsimLevelScore> levels;
  (void)CwSsimPyramid(pred, ref, valid, options, CwSsimLevelFast, &levels);
  return levels;
}

std::vector<CwSsimLevelScore> CwSsimLevelsReference(const io::Image& pred, const io::Image& ref,
                                                    const PixelMask& valid, const CwSsimOptions& options) {
  std::vector<CwSsimLevelScore> levels;
  (void)CwSsimPyramid(pred, ref, valid, options, CwSsimLevelReference, &levels);
  return levels;
}

void ImageMetricOptions::Check() const {
  if (!(peak > 0)) Fail("the PSNR peak must be positive, got {}", peak);
  ssim.Check();
  cw_ssim.Check();
}

ImageScores ScoreImage(const io::Image& pred, const io::Image& ref, const PixelMask& valid,
                       const ImageMetricOptions& options) {
  CheckPair(pred, ref, valid);
  options.Check();
  ImageScores s;
  s.valid_pixels = valid.empty() ? static_cast<std::int64_t>(pred.width) * pred.height
                                 : static_cast<std::int64_t>(std::count(valid.begin(), valid.end(), 1));
  s.psnr_db = Psnr(pred, ref, valid, options.peak);
  s.psnr_hist_db = PsnrAfterHistogramMatching(pred, ref, valid, options.peak);
  s.ssim = Ssim(pred, ref, valid, options.ssim);
  s.cw_ssim = CwSsim(pred, ref, valid, options.cw_ssim);
  return s;
}

GaussianFit FitGaussian(const Eigen::MatrixXd& samples) {
  if (samples.rows() < 2) Fail("a Gaussian fit needs at least 2 samples, got {}", samples.rows());
  GaussianFit fit;
  fit.mean = samples.colwise().mean().transpose();
  const Eigen::MatrixXd centred = samples.rowwise() - fit.mean.transpose();
  fit.covariance = (centred.transpose() * centred) / static_cast<double>(samples.rows() - 1);
  return fit;
}

double FrechetDistance(const GaussianFit& a, const GaussianFit& b) {
  const Eigen::Index d = a.mean.size();
  if (b.mean.size() != d || a.covariance.rows() != d || a.covariance.cols() != d || b.covariance.rows() != d ||
      b.covariance.cols() != d) {
    Fail("Frechet distance between Gaussians of dimension {} and {}", d, b.mean.size());
  }
  const Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> ea(a.covariance);
  const Eigen::VectorXd root = ea.eigenvalues().cwiseMax(0.0).cwiseSqrt();
  const Eigen::MatrixXd sqrt_a = ea.eigenvectors() * root.asDiagonal() * ea.eigenvectors().transpose();
  Eigen::MatrixXd m = sqrt_a * b.covariance * sqrt_a;
  m = 0.5 * (m + m.transpose());  // symmetric up to rounding
  const Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> em(m, Eigen::EigenvaluesOnly);
  const double trace_sqrt = em.eigenvalues().cwiseMax(0.0).cwiseSqrt().sum();
  const double d2 = (a.mean - b.mean).squaredNorm() + a.covariance.trace() + b.covariance.trace() - 2 * trace_sqrt;
  return std::max(d2, 0.0);  // a rounding-level negative value of identical sets
}

double FrechetDistance(const Eigen::MatrixXd& x, const Eigen::MatrixXd& y) {
  if (x.cols() != y.cols()) Fail("feature dimensions differ: {} and {}", x.cols(), y.cols());
  return FrechetDistance(FitGaussian(x), FitGaussian(y));
}

void MmdOptions::Check() const {
  if (!(sigma > 0)) Fail("MMD kernel sigma must be positive, got {}", sigma);
  if (!(scale > 0)) Fail("MMD scale must be positive, got {}", scale);
}

namespace {

void CheckMmdSets(const Eigen::MatrixXd& x, const Eigen::MatrixXd& y, const MmdOptions& o) {
  o.Check();
  if (x.cols() != y.cols()) Fail("feature dimensions differ: {} and {}", x.cols(), y.cols());
  const Eigen::Index need = o.estimator == MmdEstimator::kUnbiased ? 2 : 1;
  if (x.rows() < need || y.rows() < need) {
    Fail("MMD needs at least {} embeddings per set, got {} and {}", need, x.rows(), y.rows());
  }
}

// scale * MMD^2 from the kernel sums over all pairs (s..) and over the diagonals of Kxx and Kyy (s.._diag).
double Combine(double sxx, double sxx_diag, double syy, double syy_diag, double sxy, double n, double m,
               const MmdOptions& o) {
  double v = 0;
  if (o.estimator == MmdEstimator::kBiased) {
    v = sxx / (n * n) + syy / (m * m) - 2 * sxy / (n * m);
  } else {
    v = (sxx - sxx_diag) / (n * (n - 1)) + (syy - syy_diag) / (m * (m - 1)) - 2 * sxy / (n * m);
  }
  return o.scale * v;
}

}  // namespace

double Mmd(const Eigen::MatrixXd& x, const Eigen::MatrixXd& y, const MmdOptions& options) {
  CheckMmdSets(x, y, options);
  const double gamma = 1.0 / (2 * options.sigma * options.sigma);
  const Eigen::VectorXd nx = x.rowwise().squaredNorm(), ny = y.rowwise().squaredNorm();
  auto kernel_sum = [gamma](const Eigen::MatrixXd& gram, const Eigen::VectorXd& na, const Eigen::VectorXd& nb,
                            double* diag) {
    double s = 0, sd = 0;
    for (Eigen::Index j = 0; j < gram.cols(); ++j)
      for (Eigen::Index i = 0; i < gram.rows(); ++i) {
        const double d2 = std::max(na(i) + nb(j) - 2 * gram(i, j), 0.0);
        const double k = std::exp(-gamma * d2);
        s += k;
        if (i == j) sd += k;
      }
    if (diag != nullptr) *diag = sd;
    return s;
  };
  double dxx = 0, dyy = 0;
  const double sxx = kernel_sum(x * x.transpose(), nx, nx, &dxx);
  const double syy = kernel_sum(y * y.transpose(), ny, ny, &dyy);
  const double sxy = kernel_sum(x * y.transpose(), nx, ny, nullptr);
  return Combine(sxx, dxx, syy, dyy, sxy, static_cast<double>(x.rows()), static_cast<double>(y.rows()), options);
}

double MmdReference(const Eigen::MatrixXd& x, const Eigen::MatrixXd& y, const MmdOptions& options) {
  CheckMmdSets(x, y, options);
  auto k = [&](const Eigen::MatrixXd& a, Eigen::Index i, const Eigen::MatrixXd& b, Eigen::Index j) {
    double d2 = 0;
    for (Eigen::Index c = 0; c < a.cols(); ++c) d2 += (a(i, c) - b(j, c)) * (a(i, c) - b(j, c));
    return std::exp(-d2 / (2 * options.sigma * options.sigma));
  };
  double sxx = 0, syy = 0, sxy = 0;
  for (Eigen::Index i = 0; i < x.rows(); ++i)
    for (Eigen::Index j = 0; j < x.rows(); ++j) sxx += k(x, i, x, j);
  for (Eigen::Index i = 0; i < y.rows(); ++i)
    for (Eigen::Index j = 0; j < y.rows(); ++j) syy += k(y, i, y, j);
  for (Eigen::Index i = 0; i < x.rows(); ++i)
    for (Eigen::Index j = 0; j < y.rows(); ++j) sxy += k(x, i, y, j);
  // k(x, x) = 1 on the diagonals.
  return Combine(sxx, static_cast<double>(x.rows()), syy, static_cast<double>(y.rows()), sxy,
                 static_cast<double>(x.rows()), static_cast<double>(y.rows()), options);
}

}  // namespace satsplat::eval
