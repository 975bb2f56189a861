#include "optim/losses.h"

#include <fmt/format.h>

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <cstddef>
#include <string>
#include <vector>

#include "splat/image_formation.h"
#include "splat/image_formation_math.h"
#include "util/error.h"
#include "util/options.h"
#include "util/ordered_sum.h"

namespace satsplat::optim {
namespace {

// Images of at least this many pixels are filtered with OpenMP (below it the thread start-up dominates).
constexpr std::size_t kParallelMinPixels = 4096;

template <typename T>
std::string ShapeOf(const Image<T>& image) {
  return fmt::format("{}x{}x{}", image.channels, image.height, image.width);
}

template <typename T>
void CheckData(const char* function, const char* what, const Image<T>& image) {
  if (image.channels < 0 || image.height < 0 || image.width < 0 ||
      image.data.size() != static_cast<std::size_t>(image.channels) * image.plane()) {
    Fail("optim::{}: {} has {} values for shape {}", function, what, image.data.size(), ShapeOf(image));
  }
}

template <typename T>
void CheckNonEmpty(const char* function, const char* what, const Image<T>& image) {
  CheckData(function, what, image);
  if (image.empty() || image.height == 0 || image.width == 0) {
    Fail("optim::{}: {} is empty ({})", function, what, ShapeOf(image));
  }
}

template <typename T>
void CheckShape(const char* function, const char* what, const Image<T>& image, int channels, int height,
                int width) {
  CheckData(function, what, image);
  if (image.channels != channels || image.height != height || image.width != width) {
    Fail("optim::{}: {} is {}, expected {}x{}x{}", function, what, ShapeOf(image), channels, height, width);
  }
}

// Per-pixel weights of an optional 1 x H x W mask: max(mask, 0), or 1 everywhere without a mask.
template <typename T>
class PixelWeights {
 public:
  PixelWeights(const char* function, const Image<T>* mask, int height, int width) : mask_(mask) {
    if (mask_ != nullptr) {
      CheckShape(function, "mask", *mask_, 1, height, width);
      for (const T m : mask_->data) total_ += std::max(static_cast<double>(m), 0.0);
    } else {
      total_ = static_cast<double>(height) * width;
    }
  }
  double operator[](std::size_t pixel) const {
    return mask_ == nullptr ? 1.0 : std::max(static_cast<double>(mask_->data[pixel]), 0.0);
  }
  double total() const { return total_; }

 private:
  const Image<T>* mask_;
  double total_ = 0.0;
};

// Shapes `out` like `like` and zeroes it, reusing its storage (no reallocation when the size is unchanged).
template <typename T>
void ResizeLike(const Image<T>& like, Image<T>* out) {
  out->channels = like.channels;
  out->height = like.height;
  out->width = like.width;
  out->data.assign(like.data.size(), T(0));
}

// sum over the values i of `image` whose pixel has a weight m > 0 of value(i, m), per row of each channel on the
// threads (rows summed in order: the same on any thread count). value may write its own gradient entries.
template <typename T, typename Value>
double SumWeightedValues(const Image<T>& image, const PixelWeights<T>& weights, const Value& value) {
  const std::size_t plane = image.plane(), w = static_cast<std::size_t>(image.width);
  return OrderedSum(std::ptrdiff_t(image.channels) * image.height, image.data.size() >= kParallelMinPixels,
                    [&](std::ptrdiff_t block) {
                      const std::size_t c = static_cast<std::size_t>(block / image.height);
                      const std::size_t p0 = static_cast<std::size_t>(block % image.height) * w;
                      double part = 0.0;
                      for (std::size_t p = p0; p < p0 + w; ++p) {
                        const double m = weights[p];
                        if (m > 0.0) part += value(c * plane + p, m);
                      }
                      return part;
                    });
}

// Shared body of the per-pixel losses: mean over channels and valid pixels of f(value) with derivative df.
template <typename T, typename Fn, typename DFn>
double PerPixelMean(const char* function, const Image<T>& input, const NonDeduced<Image<T>>* mask,
                    NonDeduced<Image<T>>* grad, Fn f, DFn df) {
  CheckNonEmpty(function, "input", input);
  const PixelWeights<T> weights(function, mask, input.height, input.width);
  if (grad != nullptr) ResizeLike(input, grad);
  if (weights.total() <= 0.0) return 0.0;
  const double norm = 1.0 / (weights.total() * input.channels);
  const double sum = SumWeightedValues(input, weights, [&](std::size_t i, double m) {
    const double v = static_cast<double>(input.data[i]);
    if (grad != nullptr) grad->data[i] = static_cast<T>(m * norm * df(v));
    return m * f(v);
  });
  return sum * norm;
}

// ---- SSIM ----------------------------------------------------------------------------------------------------
// Border handling: the Gaussian window is truncated to the image and renormalised to sum 1 (a weighted mean over
// the pixels that exist), so a constant image has exactly its value as local mean and zero variance up to the
// border; 3DGS's zero padding instead darkens the border means. The renormalised filter G is no longer symmetric;
// with Z the (separable) in-image weight of each window and G0 the zero-padded filter, G x = G0 x / Z and
// G^T y = G0 (y / Z), which is how the backward applies it.

// The two passes of the separable filter on one row, compiled also for x86-64-v3 (AVX2 + FMA) and picked at
// run time where GCC targets x86-64 (the SSIM's filters were a tenth of a training step on SSE2).
#if defined(__x86_64__) && defined(__GNUC__) && !defined(__clang__)
#define SATSPLAT_FILTER_CLONES __attribute__((target_clones("arch=x86-64-v3", "default")))
#else
#define SATSPLAT_FILTER_CLONES
#endif

// dst[col] = sum_k taps[k] src[col + k] over k in [-r, r], zero outside the row of w values (taps centred).
template <typename T>
SATSPLAT_FILTER_CLONES void ConvolveRow(const T* src, int w, const T* taps, int r, T* dst) {
  std::fill(dst, dst + w, T(0));
  // One shifted axpy per tap (vectorises over the columns); taps falling outside the row are skipped.
  for (int k = -std::min(r, w - 1); k <= std::min(r, w - 1); ++k) {
    const T t = taps[k];
    const int begin = std::max(0, -k), end = std::min(w, w - k);
    const T* shifted = src + k;
    for (int col = begin; col < end; ++col) dst[col] += t * shifted[col];
  }
}

// Output row `row` of the column pass over the h x w plane `tmp`: sum_k taps[k] tmp[row + k] (zero outside),
// times row_scale * col_scale[col] when col_scale is given.
template <typename T>
SATSPLAT_FILTER_CLONES void ConvolveColumn(const T* tmp, int h, int w, int row, const T* taps, int r, T row_scale,
                                           const T* col_scale, T* dst) {
  std::fill(dst, dst + w, T(0));
  const int lo = std::max(-r, -row), hi = std::min(r, h - 1 - row);
  for (int k = lo; k <= hi; ++k) {
    const T* src = tmp + static_cast<std::size_t>(row + k) * w;
    const T t = taps[k];
    for (int col = 0; col < w; ++col) dst[col] += t * src[col];
  }
  if (col_scale != nullptr)
    for (int col = 0; col < w; ++col) dst[col] *= row_scale * col_scale[col];
}

// The renormalised window G = diag(1/Z) G0 as row and column passes (the caller runs the row pass of every row,
// then the column pass of every row). G^T y = G0 (y / Z): the transpose scales its input (ScaleRow) before the
// row pass and does not scale the column pass's output.
template <typename T>
class GaussianFilter {
 public:
  GaussianFilter(int height, int width) : height_(height), width_(width), radius_(kSsimRadius) {
    const double sum = SsimTapSum();
    for (int k = -radius_; k <= radius_; ++k) taps_.push_back(static_cast<T>(SsimTapWeight(k) / sum));
    for (int i = 0; i < height_; ++i) inv_z_row_.push_back(static_cast<T>(SsimInsideInverse(i, height_)));
    for (int i = 0; i < width_; ++i) inv_z_col_.push_back(static_cast<T>(SsimInsideInverse(i, width_)));
  }

  // Row pass of one row (w values) into dst.
  void Row(const T* src, T* dst) const { ConvolveRow(src, width_, taps_.data() + radius_, radius_, dst); }
  // Column pass for output row `row` of the row-passed plane `tmp`, scaled by 1/Z (G) or not (G^T).
  void Column(const T* tmp, int row, bool scaled, T* dst) const {
    ConvolveColumn(tmp, height_, width_, row, taps_.data() + radius_, radius_, inv_z_row_[row],
                   scaled ? inv_z_col_.data() : nullptr, dst);
  }
  // in / Z for row `row` (the input of G^T's row pass), into out.
  void ScaleRow(const T* in, int row, T* out) const {
    const T s = inv_z_row_[row];
    for (int col = 0; col < width_; ++col) out[col] = in[col] * (s * inv_z_col_[col]);
  }

 private:
  int height_, width_, radius_;
  std::vector<T> taps_;
  std::vector<T> inv_z_row_, inv_z_col_;
};

// Per channel: the SSIM map and its backward, with buffers reused across channels. Each is two parallel passes
// over the rows: the row passes of every filtered map (the products formed per row), then the column passes with
// the per-pixel formula.
// The per-pixel formula and its derivatives are loss_math.h's SsimPixel and SsimPixelGradient (in double whatever
// T is) on the filtered moments mx = G x, my = G y, exx = G x^2, eyy = G y^2, exy = G xy.
template <typename T>
class SsimChannel {
 public:
  SsimChannel(int height, int width)
      : filter_(height, width),
        h_(height),
        w_(width),
        n_(static_cast<std::size_t>(height) * width),
        parallel_(n_ >= kParallelMinPixels),
        mx_(n_),
        my_(n_),
        exx_(n_),
        eyy_(n_),
        exy_(n_),
        tmp_(kMaps * n_) {}

  // Filters x and y (H x W planes), writes the SSIM map into `ssim` (n values; nullptr: not kept) and returns
  // sum_p weight_p SSIM_p (the rows' sums added in row order: the same on any thread count).
  double Forward(const T* x, const T* y, const PixelWeights<T>& weights, T* ssim) {
    const int w = w_;
    std::vector<double> row_sum(static_cast<std::size_t>(h_), 0.0);
#pragma omp parallel if (parallel_)
    {
      std::vector<T> xx(w), yy(w), xy(w);
#pragma omp for schedule(static)
      for (int row = 0; row < h_; ++row) {
        const std::size_t o = static_cast<std::size_t>(row) * w;
        for (int col = 0; col < w; ++col) {
          xx[col] = x[o + col] * x[o + col];
          yy[col] = y[o + col] * y[o + col];
          xy[col] = x[o + col] * y[o + col];
        }
        filter_.Row(x + o, Tmp(0) + o);
        filter_.Row(y + o, Tmp(1) + o);
        filter_.Row(xx.data(), Tmp(2) + o);
        filter_.Row(yy.data(), Tmp(3) + o);
        filter_.Row(xy.data(), Tmp(4) + o);
      }
#pragma omp for schedule(static)
      for (int row = 0; row < h_; ++row) {
        const std::size_t o = static_cast<std::size_t>(row) * w;
        filter_.Column(Tmp(0), row, true, mx_.data() + o);
        filter_.Column(Tmp(1), row, true, my_.data() + o);
        filter_.Column(Tmp(2), row, true, exx_.data() + o);
        filter_.Column(Tmp(3), row, true, eyy_.data() + o);
        filter_.Column(Tmp(4), row, true, exy_.data() + o);
        double sum = 0.0;
        for (int col = 0; col < w; ++col) {
          const std::size_t p = o + col;
          const double v = Terms(p).ssim;
          if (ssim != nullptr) ssim[p] = static_cast<T>(v);
          sum += weights[p] * v;
        }
        row_sum[static_cast<std::size_t>(row)] = sum;
      }
    }
    double total = 0.0;
    for (const double v : row_sum) total += v;
    return total;
  }

  // After Forward on the same x, y: grad_x += G^T g_mx + 2 x G^T g_exx + y G^T g_exy, the gradient of
  // sum_p dloss_scale weight_p SSIM_p (dLoss/dSSIM per pixel).
  void BackwardAccumulate(const T* x, const T* y, const PixelWeights<T>& weights, double dloss_scale, T* grad_x) {
    const int w = w_;
#pragma omp parallel if (parallel_)
    {
      std::vector<T> g_mx(w), g_exx(w), g_exy(w), a(w), b(w), c(w);
#pragma omp for schedule(static)
      for (int row = 0; row < h_; ++row) {
        const std::size_t o = static_cast<std::size_t>(row) * w;
        for (int col = 0; col < w; ++col) {
          const std::size_t p = o + col;
          const double dloss = dloss_scale * weights[p];
          if (dloss == 0.0) {
            g_mx[col] = g_exx[col] = g_exy[col] = T(0);
            continue;
          }
          const SsimPixelGrad ds = SsimPixelGradient(Terms(p), mx_[p], my_[p]);
          g_mx[col] = static_cast<T>(dloss * ds.mx);
          g_exx[col] = static_cast<T>(dloss * ds.exx);
          g_exy[col] = static_cast<T>(dloss * ds.exy);
        }
        filter_.ScaleRow(g_mx.data(), row, a.data());
        filter_.Row(a.data(), Tmp(0) + o);
        filter_.ScaleRow(g_exx.data(), row, a.data());
        filter_.Row(a.data(), Tmp(1) + o);
        filter_.ScaleRow(g_exy.data(), row, a.data());
        filter_.Row(a.data(), Tmp(2) + o);
      }
#pragma omp for schedule(static)
      for (int row = 0; row < h_; ++row) {
        const std::size_t o = static_cast<std::size_t>(row) * w;
        filter_.Column(Tmp(0), row, false, a.data());
        filter_.Column(Tmp(1), row, false, b.data());
        filter_.Column(Tmp(2), row, false, c.data());
        for (int col = 0; col < w; ++col)
          grad_x[o + col] += a[col] + 2 * x[o + col] * b[col] + y[o + col] * c[col];
      }
    }
  }

 private:
  static constexpr int kMaps = 5;  // row-passed planes: the forward's five moments, the backward's three
  SsimPixelTerms Terms(std::size_t p) const { return SsimPixel(mx_[p], my_[p], exx_[p], eyy_[p], exy_[p]); }
  T* Tmp(int map) { return tmp_.data() + static_cast<std::size_t>(map) * n_; }

  GaussianFilter<T> filter_;
  int h_, w_;
  std::size_t n_;
  bool parallel_;
  std::vector<T> mx_, my_, exx_, eyy_, exy_, tmp_;
};

// L1 and SSIM of an image pair, their gradients scaled and accumulated into one buffer (ImageLoss sums both
// without a temporary image). `grad` (same size as pred, or nullptr) must hold the values to add to.
template <typename T>
double L1Accumulate(const Image<T>& pred, const Image<T>& target, const PixelWeights<T>& weights, double scale,
                    T* grad) {
  if (weights.total() <= 0.0) return 0.0;
  const double norm = 1.0 / (weights.total() * pred.channels);
  const double sum = SumWeightedValues(pred, weights, [&](std::size_t i, double m) {
    const double d = static_cast<double>(pred.data[i]) - static_cast<double>(target.data[i]);
    if (grad != nullptr) grad[i] += static_cast<T>(AbsDerivative(d) * scale * m * norm);
    return m * std::abs(d);
  });
  return sum * norm;
}

template <typename T>
double SsimLossAccumulate(const Image<T>& pred, const Image<T>& target, const PixelWeights<T>& weights,
                          double scale, T* grad) {
  if (weights.total() <= 0.0) return 0.0;
  const double norm = 1.0 / (weights.total() * pred.channels);
  const std::size_t plane = pred.plane();
  SsimChannel<T> channel(pred.height, pred.width);
  double sum = 0.0;
  for (int c = 0; c < pred.channels; ++c) {
    const T* x = pred.data.data() + c * plane;
    const T* y = target.data.data() + c * plane;
    sum += channel.Forward(x, y, weights, nullptr);  // the loss needs the map's sum only
    if (grad != nullptr) channel.BackwardAccumulate(x, y, weights, -scale * norm, grad + c * plane);
  }
  return 1.0 - sum * norm;
}

}  // namespace

// ---- Normal consistency ----------------------------------------------------------------------------------------
// With M = [W; e_z^T] and columns m0, m1, m2 of M^-1, p(x) = M^-1 [x - b; A(x)], so a difference of p between
// pixels is m0 dcol + m1 drow + m2 dA: dp/dcol = m0 + m2 a, dp/drow = m1 + m2 c with a, c the differences of A
// along columns and rows. Their cross product is linear in (a, c): t = m0 x m1 + a (m2 x m1) + c (m0 x m2)
// (m2 x m2 = 0). Its component along the view direction d is a constant: writing dp/dcol = q1 + alpha d,
// dp/drow = q2 + beta d with W q = e, t . d = (q1 x q2) . d whatever A is. So t never vanishes and one sign,
// fixed per camera, orients every N towards the camera, and N = sign t / |t| is smooth in A.
NormalCoeffs NormalGeometryOf(const char* function, const splat::AffineCamera& camera) {
  if (!camera.W.allFinite()) Fail("optim::{}: camera W is not finite", function);
  Eigen::Matrix3d m;
  m.topRows<2>() = camera.W;
  m.row(2) << 0.0, 0.0, 1.0;
  const double det = m.determinant();  // = the 2x2 x-y block of W
  if (!(std::abs(det) > 1e-12 * camera.W.squaredNorm())) {
    Fail("optim::{}: camera W's x-y block is singular (det {}): a horizontal view does not see altitude", function,
         det);
  }
  const Eigen::Matrix3d inv = m.inverse();
  const Eigen::Vector3d m0 = inv.col(0), m1 = inv.col(1), m2 = inv.col(2);
  const Eigen::Vector3d t0 = m0.cross(m1), t_col = m2.cross(m1), t_row = m0.cross(m2);
  NormalCoeffs g;
  for (int k = 0; k < 3; ++k) g.t0[k] = t0[k], g.t_col[k] = t_col[k], g.t_row[k] = t_row[k];
  g.sign = t0.dot(camera.ViewDirection()) > 0 ? -1.0 : 1.0;
  return g;
}

namespace {

template <typename T>
void CheckAltitudeForCamera(const char* function, const Image<T>& altitude, const splat::AffineCamera& camera) {
  if (camera.width <= 0 || camera.height <= 0) {
    Fail("optim::{}: camera has an empty image {}x{}", function, camera.width, camera.height);
  }
  CheckShape(function, "altitude", altitude, 1, camera.height, camera.width);
}

}  // namespace

void LossWeights::Check() const {
  SATSPLAT_CHECK_OPTION_FINITE_GE(img, 0.0);
  SATSPLAT_CHECK_OPTION_FINITE_GE(depth, 0.0);
  SATSPLAT_CHECK_OPTION_RANGE(ssim, 0.0, 1.0);  // it mixes L1 and SSIM
  SATSPLAT_CHECK_OPTION_FINITE_GE(ent, 0.0);
  SATSPLAT_CHECK_OPTION_FINITE_GE(shadow, 0.0);
  SATSPLAT_CHECK_OPTION_FINITE_GE(norm, 0.0);
  SATSPLAT_CHECK_OPTION_FINITE_GE(dist, 0.0);
  SATSPLAT_CHECK_OPTION_FINITE_GE(refine_dist, 0.0);
  SATSPLAT_CHECK_OPTION_FINITE_GE(refine_norm, 0.0);
  SATSPLAT_CHECK_OPTION_FINITE_GE(refine_ent, 0.0);
}

template <typename T>
double L1Loss(const Image<T>& pred, const Image<T>& target, const NonDeduced<Image<T>>* mask,
              NonDeduced<Image<T>>* grad) {
  CheckNonEmpty("L1Loss", "pred", pred);
  CheckShape("L1Loss", "target", target, pred.channels, pred.height, pred.width);
  const PixelWeights<T> weights("L1Loss", mask, pred.height, pred.width);
  if (grad != nullptr) ResizeLike(pred, grad);
  return L1Accumulate(pred, target, weights, 1.0, grad != nullptr ? grad->data.data() : nullptr);
}

template <typename T>
Image<T> SsimMap(const Image<T>& pred, const Image<T>& target) {
  CheckNonEmpty("SsimMap", "pred", pred);
  CheckShape("SsimMap", "target", target, pred.channels, pred.height, pred.width);
  Image<T> out(pred.channels, pred.height, pred.width);
  SsimChannel<T> channel(pred.height, pred.width);
  const PixelWeights<T> all("SsimMap", nullptr, pred.height, pred.width);
  const std::size_t plane = pred.plane();
  for (int c = 0; c < pred.channels; ++c) {
    channel.Forward(pred.data.data() + c * plane, target.data.data() + c * plane, all,
                    out.data.data() + c * plane);
  }
  return out;
}

template <typename T>
double SsimLoss(const Image<T>& pred, const Image<T>& target, const NonDeduced<Image<T>>* mask,
                NonDeduced<Image<T>>* grad) {
  CheckNonEmpty("SsimLoss", "pred", pred);
  CheckShape("SsimLoss", "target", target, pred.channels, pred.height, pred.width);
  const PixelWeights<T> weights("SsimLoss", mask, pred.height, pred.width);
  if (grad != nullptr) ResizeLike(pred, grad);
  return SsimLossAccumulate(pred, target, weights, 1.0, grad != nullptr ? grad->data.data() : nullptr);
}

template <typename T>
double ImageLoss(const Image<T>& pred, const Image<T>& target, const NonDeduced<Image<T>>* mask,
                 double lambda_ssim, NonDeduced<Image<T>>* grad) {
  if (!(lambda_ssim >= 0.0 && lambda_ssim <= 1.0)) {
    Fail("optim::ImageLoss: lambda_ssim {} not in [0, 1]", lambda_ssim);
  }
  CheckNonEmpty("ImageLoss", "pred", pred);
  CheckShape("ImageLoss", "target", target, pred.channels, pred.height, pred.width);
  const PixelWeights<T> weights("ImageLoss", mask, pred.height, pred.width);
  if (grad != nullptr) ResizeLike(pred, grad);
  T* g = grad != nullptr ? grad->data.data() : nullptr;
  const double l1 = L1Accumulate(pred, target, weights, 1.0 - lambda_ssim, g);
  // lambda_ssim = 0 skips the SSIM filters altogether.
  const double ssim = lambda_ssim > 0.0 ? SsimLossAccumulate(pred, target, weights, lambda_ssim, g) : 0.0;
  return (1.0 - lambda_ssim) * l1 + lambda_ssim * ssim;
}

template <typename T>
double ShadowEntropyLoss(const Image<T>& visibility, const NonDeduced<Image<T>>* mask,
                         NonDeduced<Image<T>>* grad) {
  return PerPixelMean("ShadowEntropyLoss", visibility, mask, grad, ClampedEntropy, ClampedEntropyDerivative);
}

// Logits per block of OpacityEntropyLoss's sum (blocks added in order: the same sum on any thread count).
constexpr Eigen::Index kEntropyBlock = 4096;

template <typename T>
double OpacityEntropyLoss(const Eigen::Matrix<T, Eigen::Dynamic, 1>& opacity_logits,
                          NonDeduced<Eigen::Matrix<T, Eigen::Dynamic, 1>>* grad) {
  const Eigen::Index n = opacity_logits.size();
  if (grad != nullptr) grad->setZero(n);
  if (n == 0) return 0.0;
  // loss_math.h's OpacityEntropyOfLogit per logit, in blocks of kEntropyBlock logits on the threads, the blocks'
  // sums added in order (any thread count).
  for (Eigen::Index i = 0; i < n; ++i) {
    const double l = static_cast<double>(opacity_logits[i]);
    if (!std::isfinite(l)) Fail("optim::OpacityEntropyLoss: logit {} is {}", i, l);
  }
  const double norm = 1.0 / static_cast<double>(n);
  const Eigen::Index blocks = (n + kEntropyBlock - 1) / kEntropyBlock;
  std::vector<double> block_sum(static_cast<std::size_t>(blocks), 0.0);
#pragma omp parallel for schedule(static) if (n >= 4 * kEntropyBlock)
  for (Eigen::Index blk = 0; blk < blocks; ++blk) {
    double part = 0.0;
    for (Eigen::Index i = blk * kEntropyBlock; i < std::min(n, (blk + 1) * kEntropyBlock); ++i) {
      const LogitEntropy h = OpacityEntropyOfLogit(static_cast<double>(opacity_logits[i]));
      part += h.value;
      if (grad != nullptr) (*grad)[i] = static_cast<T>(h.derivative * norm);
    }
    block_sum[static_cast<std::size_t>(blk)] = part;
  }
  double sum = 0.0;
  for (const double part : block_sum) sum += part;
  return sum * norm;
}

template <typename T>
double DistortionLoss(const Image<T>& distortion, const NonDeduced<Image<T>>* mask, NonDeduced<Image<T>>* grad) {
  return PerPixelMean(
      "DistortionLoss", distortion, mask, grad, [](double v) { return v; }, [](double) { return 1.0; });
}

template <typename T>
Image<T> SurfaceNormalsFromAltitude(const Image<T>& altitude, const splat::AffineCamera& camera) {
  CheckAltitudeForCamera("SurfaceNormalsFromAltitude", altitude, camera);
  const NormalCoeffs g = NormalGeometryOf("SurfaceNormalsFromAltitude", camera);
  const int h = altitude.height, w = altitude.width;
  const std::size_t plane = altitude.plane();
  Image<T> out(3, h, w);
  for (int row = 0; row < h; ++row) {
    for (int col = 0; col < w; ++col) {
      const std::size_t p = static_cast<std::size_t>(row) * w + col;
      const T* a = altitude.data.data() + p;
      double t_hat[3];
      SurfaceDirection(g, LineDifference(a, col, w, 1), LineDifference(a, row, h, w), t_hat);
      for (int k = 0; k < 3; ++k) out.data[k * plane + p] = static_cast<T>(g.sign * t_hat[k]);
    }
  }
  return out;
}

template <typename T>
double NormalConsistencyLoss(const Image<T>& normal_blend, const Image<T>& alpha, const Image<T>& altitude,
                             const splat::AffineCamera& camera, const NonDeduced<Image<T>>* mask,
                             NonDeduced<Image<T>>* grad_normal, NonDeduced<Image<T>>* grad_alpha,
                             NonDeduced<Image<T>>* grad_altitude) {
  constexpr const char* kName = "NormalConsistencyLoss";
  CheckAltitudeForCamera(kName, altitude, camera);
  const int h = altitude.height, w = altitude.width;
  CheckShape(kName, "normal_blend", normal_blend, 3, h, w);
  CheckShape(kName, "alpha", alpha, 1, h, w);
  const NormalCoeffs g = NormalGeometryOf(kName, camera);
  const PixelWeights<T> weights(kName, mask, h, w);
  if (grad_normal != nullptr) ResizeLike(normal_blend, grad_normal);
  if (grad_alpha != nullptr) ResizeLike(alpha, grad_alpha);
  if (grad_altitude != nullptr) ResizeLike(altitude, grad_altitude);
  if (weights.total() <= 0.0) return 0.0;
  const double norm = 1.0 / weights.total();
  const std::size_t plane = altitude.plane();
  // dLoss/d(difference along columns, rows) per pixel, gathered to the altitudes afterwards.
  std::vector<double> g_col, g_row;
  if (grad_altitude != nullptr) {
    g_col.assign(plane, 0.0);
    g_row.assign(plane, 0.0);
  }
  double sum = 0.0;
  const bool parallel = plane >= kParallelMinPixels;
#pragma omp parallel for schedule(static) reduction(+ : sum) if (parallel)
  for (int row = 0; row < h; ++row) {
    for (int col = 0; col < w; ++col) {
      const std::size_t p = static_cast<std::size_t>(row) * w + col;
      const double m = weights[p];
      if (m <= 0.0) continue;
      const T* a = altitude.data.data() + p;
      const double blend[3] = {static_cast<double>(normal_blend.data[p]),
                               static_cast<double>(normal_blend.data[plane + p]),
                               static_cast<double>(normal_blend.data[2 * plane + p])};
      const NormalPixel r = NormalConsistencyAt(g, LineDifference(a, col, w, 1), LineDifference(a, row, h, w),
                                                blend, static_cast<double>(alpha.data[p]), m, norm);
      sum += r.value;
      if (grad_alpha != nullptr) grad_alpha->data[p] = static_cast<T>(m * norm);
      if (grad_normal != nullptr) {
        for (int k = 0; k < 3; ++k) grad_normal->data[k * plane + p] = static_cast<T>(-m * norm * r.normal[k]);
      }
      if (grad_altitude != nullptr) {
        g_col[p] = r.g_col;
        g_row[p] = r.g_row;
      }
    }
  }
  if (grad_altitude != nullptr) {
#pragma omp parallel for schedule(static) if (parallel)
    for (int row = 0; row < h; ++row) {
      for (int col = 0; col < w; ++col) {
        const std::size_t p = static_cast<std::size_t>(row) * w + col;
        grad_altitude->data[p] = static_cast<T>(LineDifferenceTranspose(g_col.data() + p, col, w, 1) +
                                                LineDifferenceTranspose(g_row.data() + p, row, h, w));
      }
    }
  }
  return sum * norm;
}

template <typename T>
Image<T> SurfaceAltitude(const Image<T>& blend, const Image<T>& alpha) {
  CheckNonEmpty("SurfaceAltitude", "alpha", alpha);
  CheckShape("SurfaceAltitude", "blend", blend, 1, alpha.height, alpha.width);
  Image<T> a = blend;
  const splat::image_formation_detail::NormaliseByAlphaFn<T> f{a.data.data(), alpha.data.data(), a.data.data(),
                                                               static_cast<T>(splat::kAltitudeAlphaEps)};
  for (std::size_t k = 0; k < a.data.size(); ++k) f(static_cast<long long>(k));
  return a;
}

template <typename T>
void SurfaceAltitudeBackward(const Image<T>& surface_altitude, const Image<T>& alpha, const Image<T>& grad,
                             NonDeduced<Image<T>>* grad_blend, NonDeduced<Image<T>>* grad_alpha) {
  const char* f = "SurfaceAltitudeBackward";
  CheckNonEmpty(f, "alpha", alpha);
  CheckShape(f, "surface altitude", surface_altitude, 1, alpha.height, alpha.width);
  CheckShape(f, "gradient", grad, 1, alpha.height, alpha.width);
  CheckShape(f, "blend gradient", *grad_blend, 1, alpha.height, alpha.width);
  CheckShape(f, "alpha gradient", *grad_alpha, 1, alpha.height, alpha.width);
  const splat::image_formation_detail::NormaliseByAlphaBackwardFn<T, true> add{
      surface_altitude.data.data(), alpha.data.data(),       grad.data.data(),
      grad_blend->data.data(),      grad_alpha->data.data(), static_cast<T>(splat::kAltitudeAlphaEps)};
  for (std::size_t k = 0; k < grad.data.size(); ++k) add(static_cast<long long>(k));
}

template <typename T>
double PearsonDepthLoss(const Image<T>& rendered, const Image<T>& mono, const NonDeduced<Image<T>>* mask,
                        NonDeduced<Image<T>>* grad) {
  constexpr const char* kName = "PearsonDepthLoss";
  CheckNonEmpty(kName, "rendered", rendered);
  CheckShape(kName, "rendered", rendered, 1, rendered.height, rendered.width);
  CheckShape(kName, "mono", mono, 1, rendered.height, rendered.width);
  const PixelWeights<T> weights(kName, mask, rendered.height, rendered.width);
  if (grad != nullptr) ResizeLike(rendered, grad);
  const double total = weights.total();
  if (total <= 0.0) return 1.0;
  const std::size_t plane = rendered.plane();
  // Two passes (means, then centred sums) for accuracy.
  double sum_r = 0.0, sum_m = 0.0;
  for (std::size_t p = 0; p < plane; ++p) {
    sum_r += weights[p] * static_cast<double>(rendered.data[p]);
    sum_m += weights[p] * static_cast<double>(mono.data[p]);
  }
  const double mean_r = sum_r / total, mean_m = sum_m / total;
  double s_rm = 0.0, s_rr = 0.0, s_mm = 0.0;
  for (std::size_t p = 0; p < plane; ++p) {
    const double wgt = weights[p];
    const double a = static_cast<double>(rendered.data[p]) - mean_r,
                 b = static_cast<double>(mono.data[p]) - mean_m;
    s_rm += wgt * a * b;
    s_rr += wgt * a * a;
    s_mm += wgt * b * b;
  }
  if (s_rr / total <= kPearsonVarianceFloor || s_mm / total <= kPearsonVarianceFloor) return 1.0;
  const double denom = std::sqrt(s_rr * s_mm);
  const double corr = s_rm / denom;
  if (grad != nullptr) {
    for (std::size_t p = 0; p < plane; ++p) {
      const double wgt = weights[p];
      if (wgt <= 0.0) continue;
      const double a = static_cast<double>(rendered.data[p]) - mean_r,
                   b = static_cast<double>(mono.data[p]) - mean_m;
      grad->data[p] = static_cast<T>(PearsonPixelGradient(wgt, a, b, denom, corr, s_rr));
    }
  }
  return 1.0 - corr;
}

#define SATSPLAT_OPTIM_LOSSES_INSTANTIATE(T)                                                                  \
  template double L1Loss<T>(const Image<T>&, const Image<T>&, const Image<T>*, Image<T>*);                    \
  template double SsimLoss<T>(const Image<T>&, const Image<T>&, const Image<T>*, Image<T>*);                  \
  template Image<T> SsimMap<T>(const Image<T>&, const Image<T>&);                                             \
  template double ImageLoss<T>(const Image<T>&, const Image<T>&, const Image<T>*, double, Image<T>*);         \
  template double ShadowEntropyLoss<T>(const Image<T>&, const Image<T>*, Image<T>*);                          \
  template double OpacityEntropyLoss<T>(const Eigen::Matrix<T, Eigen::Dynamic, 1>&,                           \
                                        Eigen::Matrix<T, Eigen::Dynamic, 1>*);                                \
  template double DistortionLoss<T>(const Image<T>&, const Image<T>*, Image<T>*);                             \
  template double NormalConsistencyLoss<T>(const Image<T>&, const Image<T>&, const Image<T>&,                 \
                                           const splat::AffineCamera&, const Image<T>*, Image<T>*, Image<T>*, \
                                           Image<T>*);                                                        \
  template Image<T> SurfaceNormalsFromAltitude<T>(const Image<T>&, const splat::AffineCamera&);               \
  template double PearsonDepthLoss<T>(const Image<T>&, const Image<T>&, const Image<T>*, Image<T>*);          \
  template Image<T> SurfaceAltitude<T>(const Image<T>&, const Image<T>&);                                     \
  template void SurfaceAltitudeBackward<T>(const Image<T>&, const Image<T>&, const Image<T>&, Image<T>*,      \
                                           Image<T>*);

SATSPLAT_OPTIM_LOSSES_INSTANTIATE(float)
SATSPLAT_OPTIM_LOSSES_INSTANTIATE(double)

#undef SATSPLAT_OPTIM_LOSSES_INSTANTIATE

}  // namespace satsplat::optim
