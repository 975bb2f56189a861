// Values and gradients of the geometric optimisation's losses; gradients against central finite differences in
// double precision.
#include "optim/losses.h"

#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <functional>
#include <numbers>
#include <random>
#include <string>
#include <vector>

#include "test_main.h"
#include "util/error.h"

namespace satsplat::optim {
namespace {

using ImageD = Image<double>;
using VectorD = Eigen::VectorXd;

// Step of the central differences (double precision; truncation ~ h^2, rounding ~ 1e-16 / h).
constexpr double kStep = 1e-6;

// Central differences of `loss` over every entry of `param` against `analytic`: passes when
// max |analytic - numeric| <= rtol * max |numeric|, and the numeric gradient is not identically zero.
void ExpectGradMatches(const std::string& name, double* param, std::size_t size, const double* analytic,
                       const std::function<double()>& loss, double rtol = 1e-6) {
  double max_err = 0.0, max_num = 0.0;
  std::size_t worst = 0;
  for (std::size_t k = 0; k < size; ++k) {
    const double x0 = param[k];
    param[k] = x0 + kStep;
    const double lp = loss();
    param[k] = x0 - kStep;
    const double lm = loss();
    param[k] = x0;
    const double num = (lp - lm) / (2 * kStep);
    max_num = std::max(max_num, std::abs(num));
    const double err = std::abs(num - analytic[k]);
    if (err > max_err) {
      max_err = err;
      worst = k;
    }
  }
  EXPECT_GT(max_num, 1e-8) << name << ": numeric gradient is zero everywhere";
  EXPECT_LE(max_err, rtol * max_num) << name << ": worst entry " << worst << " analytic " << analytic[worst]
                                     << " (block max |numeric| " << max_num << ")";
}

void ExpectGradMatches(const std::string& name, ImageD* param, const ImageD& analytic,
                       const std::function<double()>& loss, double rtol = 1e-6) {
  ASSERT_EQ(analytic.data.size(), param->data.size()) << name;
  ExpectGradMatches(name, param->data.data(), param->data.size(), analytic.data.data(), loss, rtol);
}

class LossTest : public ::testing::Test {
 protected:
  ImageD Random(int c, int h, int w, double lo, double hi) {
    std::uniform_real_distribution<double> uni(lo, hi);
    ImageD out(c, h, w);
    for (double& v : out.data) v = uni(rng_);
    return out;
  }
  // Zeros, halves and ones, about a quarter of the pixels excluded.
  ImageD RandomMask(int h, int w) {
    std::uniform_int_distribution<int> pick(0, 3);
    ImageD out(1, h, w);
    for (double& v : out.data) v = std::array<double, 4>{0.0, 0.5, 1.0, 1.0}[pick(rng_)];
    out.data[0] = 0.0;
    return out;
  }
  double Uniform(double lo, double hi) { return std::uniform_real_distribution<double>(lo, hi)(rng_); }

  std::mt19937_64 rng_{satsplat::testing::TestSeed()};
};

constexpr int kC = 3, kH = 13, kW = 17;

bool AllZero(const ImageD& image) {
  return std::all_of(image.data.begin(), image.data.end(), [](double v) { return v == 0.0; });
}

// ---- L1 -------------------------------------------------------------------------------------------------------

TEST_F(LossTest, L1ValueByHand) {
  ImageD pred(2, 1, 3), target(2, 1, 3), mask(1, 1, 3);
  pred.data = {0.0, 1.0, 2.0, 0.5, 0.5, 0.5};
  target.data = {1.0, 1.0, 0.0, 0.0, 4.0, 0.25};
  mask.data = {1.0, 0.0, 1.0};
  // Valid pixels 0 and 2: |0-1| + |2-0| + |0.5-0| + |0.5-0.25| = 3.75 over 2 channels x 2 pixels.
  ImageD grad;
  EXPECT_DOUBLE_EQ(L1Loss(pred, target, &mask, &grad), 3.75 / 4);
  EXPECT_EQ(grad.data, (std::vector<double>{-0.25, 0.0, 0.25, 0.25, 0.0, 0.25}));
  // Without a mask all 6 values count: (3 + 0.5 + 3.5 + 0.25) / 6.
  EXPECT_DOUBLE_EQ(L1Loss(pred, target, nullptr, nullptr), 7.25 / 6);
}

TEST_F(LossTest, L1Gradient) {
  ImageD pred = Random(kC, kH, kW, 0, 1), target = Random(kC, kH, kW, 0, 1), mask = RandomMask(kH, kW);
  ImageD grad;
  L1Loss(pred, target, &mask, &grad);
  ExpectGradMatches("L1", &pred, grad, [&] { return L1Loss(pred, target, &mask, nullptr); });
}

// ---- SSIM -----------------------------------------------------------------------------------------------------

// Direct 2D SSIM with the truncated, renormalised Gaussian window (the documented border handling).
ImageD BruteForceSsim(const ImageD& x, const ImageD& y) {
  const int r = kSsimWindow / 2;
  ImageD out(x.channels, x.height, x.width);
  for (int c = 0; c < x.channels; ++c) {
    for (int i = 0; i < x.height; ++i) {
      for (int j = 0; j < x.width; ++j) {
        double z = 0, mx = 0, my = 0, exx = 0, eyy = 0, exy = 0;
        for (int di = -r; di <= r; ++di) {
          for (int dj = -r; dj <= r; ++dj) {
            const int ii = i + di, jj = j + dj;
            if (ii < 0 || jj < 0 || ii >= x.height || jj >= x.width) continue;
            const double g = std::exp(-(di * di + dj * dj) / (2 * kSsimSigma * kSsimSigma));
            const double a = x.at(c, ii, jj), b = y.at(c, ii, jj);
            z += g;
            mx += g * a;
            my += g * b;
            exx += g * a * a;
            eyy += g * b * b;
            exy += g * a * b;
          }
        }
        mx /= z, my /= z, exx /= z, eyy /= z, exy /= z;
        out.at(c, i, j) = (2 * mx * my + kSsimC1) * (2 * (exy - mx * my) + kSsimC2) /
                          ((mx * mx + my * my + kSsimC1) * (exx - mx * mx + eyy - my * my + kSsimC2));
      }
    }
  }
  return out;
}

TEST_F(LossTest, SsimOfImageWithItselfIsZeroLoss) {
  const ImageD x = Random(kC, kH, kW, 0, 1);
  ImageD grad;
  EXPECT_NEAR(SsimLoss(x, x, nullptr, &grad), 0.0, 1e-12);
  for (double g : grad.data) EXPECT_NEAR(g, 0.0, 1e-12);  // a maximum of SSIM
  Image<float> xf(kC, kH, kW);
  std::transform(x.data.begin(), x.data.end(), xf.data.begin(), [](double v) { return static_cast<float>(v); });
  EXPECT_NEAR(SsimLoss(xf, xf, nullptr, nullptr), 0.0, 1e-5);
}

TEST_F(LossTest, SsimOfConstantImagesByHand) {
  // Constant images: the renormalised windows give mean a and b everywhere (borders included) and no variance,
  // so SSIM = (2ab + C1) / (a^2 + b^2 + C1) at every pixel: (0.3 + 1e-4) / (0.34 + 1e-4) = 0.882387...
  const ImageD x(1, 9, 14, 0.5), y(1, 9, 14, 0.3);
  EXPECT_NEAR(SsimLoss(x, y, nullptr, nullptr), 1.0 - 0.3001 / 0.3401, 1e-12);
  EXPECT_NEAR(1.0 - SsimLoss(x, y, nullptr, nullptr), 0.882387533, 1e-9);
  // Contrast only: x = y + noise keeps the luminance term near 1 and lowers the structure term, so 0 < loss.
}

TEST_F(LossTest, SsimMapMatchesBruteForce) {
  // Also above the size where the filters run on the threads.
  for (const auto& [h, w] : {std::pair{70, 66}, std::pair{9, 23}}) {
    const ImageD x = Random(2, h, w, 0, 1), y = Random(2, h, w, 0, 1);
    const ImageD fast = SsimMap(x, y), slow = BruteForceSsim(x, y);
    ASSERT_EQ(fast.data.size(), slow.data.size());
    double worst = 0;
    for (std::size_t i = 0; i < fast.data.size(); ++i)
      worst = std::max(worst, std::abs(fast.data[i] - slow.data[i]));
    EXPECT_LT(worst, 1e-12) << h << "x" << w;
  }
  const ImageD x = Random(2, 9, 23, 0, 1), y = Random(2, 9, 23, 0, 1);
  const ImageD slow = BruteForceSsim(x, y);
  // The loss is 1 - the mean of that map.
  double mean = 0;
  for (double v : slow.data) mean += v;
  mean /= static_cast<double>(slow.data.size());
  EXPECT_NEAR(SsimLoss(x, y, nullptr, nullptr), 1.0 - mean, 1e-12);
}

TEST_F(LossTest, SsimGradient) {
  ImageD pred = Random(kC, kH, kW, 0, 1), target = Random(kC, kH, kW, 0, 1), mask = RandomMask(kH, kW);
  ImageD grad;
  SsimLoss(pred, target, &mask, &grad);
  ExpectGradMatches("SSIM", &pred, grad, [&] { return SsimLoss(pred, target, &mask, nullptr); });
}

TEST_F(LossTest, SsimGradientLargerThanWindow) {
  ImageD pred = Random(1, 24, 29, 0, 1), target = Random(1, 24, 29, 0, 1);
  ImageD grad;
  SsimLoss(pred, target, nullptr, &grad);
  ExpectGradMatches("SSIM 24x29", &pred, grad, [&] { return SsimLoss(pred, target, nullptr, nullptr); });
}

TEST_F(LossTest, SsimFloatMatchesDouble) {
  const ImageD x = Random(3, 64, 70, 0, 1), y = Random(3, 64, 70, 0, 1);  // above the OpenMP threshold
  Image<float> xf(3, 64, 70), yf(3, 64, 70);
  for (std::size_t i = 0; i < x.data.size(); ++i) {
    xf.data[i] = static_cast<float>(x.data[i]);
    yf.data[i] = static_cast<float>(y.data[i]);
  }
  // Without and with a mask (the masked pixels' gradient terms skipped in the backward's row pass).
  const ImageD mask = RandomMask(64, 70);
  Image<float> mask_f(1, 64, 70);
  for (std::size_t i = 0; i < mask.data.size(); ++i) mask_f.data[i] = static_cast<float>(mask.data[i]);
  for (const bool masked : {false, true}) {
    ImageD grad;
    Image<float> grad_f;
    EXPECT_NEAR(SsimLoss(xf, yf, masked ? &mask_f : nullptr, &grad_f),
                SsimLoss(x, y, masked ? &mask : nullptr, &grad), 1e-5)
        << masked;
    double max_g = 0, max_err = 0;
    for (std::size_t i = 0; i < grad.data.size(); ++i) {
      max_g = std::max(max_g, std::abs(grad.data[i]));
      max_err = std::max(max_err, std::abs(grad.data[i] - grad_f.data[i]));
    }
    EXPECT_GT(max_g, 0.0);
    EXPECT_LE(max_err, 1e-3 * max_g) << masked;
  }
}

TEST_F(LossTest, ImageLossCombinesL1AndSsim) {
  ImageD pred = Random(kC, kH, kW, 0, 1), target = Random(kC, kH, kW, 0, 1), mask = RandomMask(kH, kW);
  const double l1 = L1Loss(pred, target, &mask, nullptr), ssim = SsimLoss(pred, target, &mask, nullptr);
  ImageD grad;
  EXPECT_NEAR(ImageLoss(pred, target, &mask, kLambdaSsim, &grad), 0.8 * l1 + 0.2 * ssim, 1e-14);
  ExpectGradMatches("ImageLoss", &pred, grad,
                    [&] { return ImageLoss(pred, target, &mask, kLambdaSsim, nullptr); });
  EXPECT_DOUBLE_EQ(ImageLoss(pred, target, &mask, 0.0, nullptr), l1);
  EXPECT_THROW(ImageLoss(pred, target, &mask, 1.5, nullptr), satsplat::Error);
}

// ---- Entropies and distortion ---------------------------------------------------------------------------------

TEST_F(LossTest, ShadowEntropyValues) {
  EXPECT_NEAR(ShadowEntropyLoss(ImageD(1, 4, 5, 0.5), nullptr, nullptr), std::numbers::ln2, 1e-15);
  ImageD binary(1, 4, 5, 0.0);
  for (std::size_t i = 0; i < binary.data.size(); i += 2) binary.data[i] = 1.0;
  ImageD grad;
  const double h = ShadowEntropyLoss(binary, nullptr, &grad);
  EXPECT_GE(h, 0.0);
  EXPECT_LT(h, 1e-4);
  EXPECT_TRUE(AllZero(grad));  // the clamp is flat at 0 and 1: no NaN, no push
  // Symmetric: H(0.2) = H(0.8) = -(0.2 ln 0.2 + 0.8 ln 0.8).
  EXPECT_NEAR(ShadowEntropyLoss(ImageD(1, 2, 2, 0.8), nullptr, nullptr),
              -(0.2 * std::log(0.2) + 0.8 * std::log(0.8)), 1e-15);
}

TEST_F(LossTest, ShadowEntropyGradient) {
  ImageD v = Random(1, kH, kW, 0.05, 0.95), mask = RandomMask(kH, kW);
  ImageD grad;
  ShadowEntropyLoss(v, &mask, &grad);
  ExpectGradMatches("ShadowEntropy", &v, grad, [&] { return ShadowEntropyLoss(v, &mask, nullptr); });
}

TEST_F(LossTest, OpacityEntropyValuesAndGradient) {
  EXPECT_NEAR(OpacityEntropyLoss<double>(VectorD::Zero(7), nullptr), std::numbers::ln2, 1e-15);
  VectorD saturated(4);
  saturated << -40.0, 40.0, -1e4, 1e4;
  VectorD grad;
  const double h = OpacityEntropyLoss<double>(saturated, &grad);
  EXPECT_GE(h, 0.0);
  EXPECT_LT(h, 1e-15);
  EXPECT_TRUE(grad.allFinite());
  EXPECT_NEAR(OpacityEntropyLoss<double>(VectorD(), &grad), 0.0, 0.0);
  EXPECT_EQ(grad.size(), 0);
  // sigmoid(l) = 0.8 at l = ln 4.
  EXPECT_NEAR(OpacityEntropyLoss<double>(VectorD::Constant(3, std::log(4.0)), nullptr),
              -(0.2 * std::log(0.2) + 0.8 * std::log(0.8)), 1e-14);

  VectorD logits(50);
  for (Eigen::Index i = 0; i < logits.size(); ++i) logits[i] = Uniform(-6, 6);
  OpacityEntropyLoss<double>(logits, &grad);
  ExpectGradMatches("OpacityEntropy", logits.data(), static_cast<std::size_t>(logits.size()), grad.data(),
                    [&] { return OpacityEntropyLoss<double>(logits, nullptr); });
}

TEST_F(LossTest, DistortionValueAndGradient) {
  ImageD d = Random(1, kH, kW, 0, 3), mask = RandomMask(kH, kW);
  double sum = 0, total = 0;
  for (std::size_t p = 0; p < d.data.size(); ++p) {
    sum += mask.data[p] * d.data[p];
    total += mask.data[p];
  }
  ImageD grad;
  EXPECT_NEAR(DistortionLoss(d, &mask, &grad), sum / total, 1e-14);
  ExpectGradMatches("Distortion", &d, grad, [&] { return DistortionLoss(d, &mask, nullptr); });
}

// ---- Pearson --------------------------------------------------------------------------------------------------

TEST_F(LossTest, PearsonOfAffinelyRelatedMaps) {
  const ImageD rendered = Random(1, kH, kW, 10, 30), mask = RandomMask(kH, kW);
  ImageD mono(1, kH, kW);
  for (std::size_t p = 0; p < mono.data.size(); ++p) mono.data[p] = 0.3 * rendered.data[p] + 7.0;
  ImageD grad;
  EXPECT_NEAR(PearsonDepthLoss(rendered, mono, &mask, &grad), 0.0, 1e-12);
  for (double g : grad.data) EXPECT_NEAR(g, 0.0, 1e-12);  // a minimum
  for (std::size_t p = 0; p < mono.data.size(); ++p) mono.data[p] = -2.5 * rendered.data[p] + 1.0;
  EXPECT_NEAR(PearsonDepthLoss(rendered, mono, &mask, nullptr), 2.0, 1e-12);
  // Values in masked-out pixels do not matter.
  ImageD scrambled = mono;
  for (std::size_t p = 0; p < mono.data.size(); ++p) {
    if (mask.data[p] == 0.0) scrambled.data[p] = 1e3;
  }
  EXPECT_NEAR(PearsonDepthLoss(rendered, scrambled, &mask, nullptr), 2.0, 1e-12);
}

TEST_F(LossTest, PearsonGradient) {
  ImageD rendered = Random(1, kH, kW, 10, 30), mono = Random(1, kH, kW, 0, 1), mask = RandomMask(kH, kW);
  for (std::size_t p = 0; p < mono.data.size(); ++p) mono.data[p] += 0.02 * rendered.data[p];  // correlated
  ImageD grad;
  PearsonDepthLoss(rendered, mono, &mask, &grad);
  ExpectGradMatches("Pearson", &rendered, grad, [&] { return PearsonDepthLoss(rendered, mono, &mask, nullptr); });
}

TEST_F(LossTest, PearsonOfConstantMapIsOneWithZeroGradient) {
  const ImageD varying = Random(1, kH, kW, 0, 1), constant(1, kH, kW, 123.25);
  ImageD grad;
  EXPECT_EQ(PearsonDepthLoss(constant, varying, nullptr, &grad), 1.0);
  EXPECT_TRUE(AllZero(grad));
  EXPECT_EQ(PearsonDepthLoss(varying, constant, nullptr, &grad), 1.0);
  EXPECT_TRUE(AllZero(grad));
  // One valid pixel is constant too.
  ImageD one(1, kH, kW, 0.0);
  one.data[5] = 1.0;
  EXPECT_EQ(PearsonDepthLoss(varying, varying, &one, &grad), 1.0);
  EXPECT_TRUE(AllZero(grad));
}

// ---- Normal consistency ---------------------------------------------------------------------------------------

// An oblique affine camera: the paper's basis (section multiscale) for elevation / azimuth, zoom, plus skew.
splat::AffineCamera ObliqueCamera(double elevation_deg, double azimuth_deg, double zoom, double skew, int width,
                                  int height) {
  const double el = elevation_deg * std::numbers::pi / 180, az = azimuth_deg * std::numbers::pi / 180;
  const Eigen::Vector3d f(-std::cos(el) * std::sin(az), -std::cos(el) * std::cos(az), std::sin(el));
  const Eigen::Vector3d up(0, 0, -1);
  const Eigen::Vector3d u = f.cross(up).normalized(), v = f.cross(u);
  splat::AffineCamera camera;
  camera.W.row(0) = zoom * u.transpose();
  camera.W.row(1) = zoom * v.transpose() + skew * u.transpose();
  camera.b = Eigen::Vector2d(0.5 * width, 0.5 * height);
  camera.width = width;
  camera.height = height;
  return camera;
}

// Altitude at each pixel of the plane z = g . (x, y) + z0 seen by the camera (exact: solve W p + b = x on it).
ImageD PlaneAltitude(const splat::AffineCamera& camera, const Eigen::Vector2d& g, double z0) {
  Eigen::Matrix3d m;
  m.topRows<2>() = camera.W;
  m.row(2) << -g.x(), -g.y(), 1.0;
  const Eigen::Matrix3d inv = m.inverse();
  ImageD out(1, camera.height, camera.width);
  for (int row = 0; row < camera.height; ++row) {
    for (int col = 0; col < camera.width; ++col) {
      const Eigen::Vector3d rhs(col - camera.b.x(), row - camera.b.y(), z0);
      out.at(0, row, col) = (inv * rhs).z();
    }
  }
  return out;
}

Eigen::Vector3d PlaneNormalFacing(const Eigen::Vector2d& g, const splat::AffineCamera& camera) {
  Eigen::Vector3d n = Eigen::Vector3d(-g.x(), -g.y(), 1.0).normalized();
  if (n.dot(camera.ViewDirection()) > 0) n = -n;
  return n;
}

TEST_F(LossTest, NormalsOfTiltedPlaneMatchAnalyticNormal) {
  for (int trial = 0; trial < 5; ++trial) {
    const splat::AffineCamera camera =
        ObliqueCamera(Uniform(40, 85), Uniform(-180, 180), Uniform(0.5, 2.0), Uniform(-0.2, 0.2), kW, kH);
    const Eigen::Vector2d g(Uniform(-0.8, 0.8), Uniform(-0.8, 0.8));
    const ImageD altitude = PlaneAltitude(camera, g, Uniform(-5, 30));
    const ImageD n = SurfaceNormalsFromAltitude(altitude, camera);
    const Eigen::Vector3d expected = PlaneNormalFacing(g, camera);
    EXPECT_LT(expected.dot(camera.ViewDirection()), 0.0);
    for (int row = 0; row < kH; ++row) {
      for (int col = 0; col < kW; ++col) {  // borders included: one-sided differences are exact on a plane
        for (int k = 0; k < 3; ++k) EXPECT_NEAR(n.at(k, row, col), expected[k], 1e-9) << trial;
      }
    }
  }
  // A flat altitude map has the up normal under any camera looking down.
  const splat::AffineCamera camera = ObliqueCamera(50, 30, 1.0, 0.1, kW, kH);
  const ImageD n = SurfaceNormalsFromAltitude(ImageD(1, kH, kW, 12.0), camera);
  EXPECT_NEAR(n.at(2, 3, 4), 1.0, 1e-12);
}

TEST_F(LossTest, NormalConsistencyZeroWhenNormalsAgreeOnAPlane) {
  const splat::AffineCamera camera = ObliqueCamera(60, 135, 1.3, 0.15, kW, kH);
  const Eigen::Vector2d g(0.4, -0.3);
  const ImageD altitude = PlaneAltitude(camera, g, 10.0);
  const Eigen::Vector3d normal = PlaneNormalFacing(g, camera);
  ImageD blend(3, kH, kW), alpha(1, kH, kW, 1.0);
  for (int k = 0; k < 3; ++k) std::fill_n(blend.data.begin() + k * kH * kW, kH * kW, normal[k]);
  EXPECT_NEAR(NormalConsistencyLoss(blend, alpha, altitude, camera, nullptr, nullptr, nullptr, nullptr), 0.0,
              1e-12);
  // A blended normal tilted away, or a wrong surface, costs something.
  ImageD tilted = blend;
  const Eigen::Vector3d other = (normal + Eigen::Vector3d(0.3, 0.0, 0.0)).normalized();
  for (int k = 0; k < 3; ++k) std::fill_n(tilted.data.begin() + k * kH * kW, kH * kW, other[k]);
  const double expected = 1.0 - other.dot(normal);
  EXPECT_NEAR(NormalConsistencyLoss(tilted, alpha, altitude, camera, nullptr, nullptr, nullptr, nullptr), expected,
              1e-12);
  EXPECT_GT(expected, 1e-3);
  const ImageD other_plane = PlaneAltitude(camera, Eigen::Vector2d(-0.2, 0.5), 10.0);
  EXPECT_GT(NormalConsistencyLoss(blend, alpha, other_plane, camera, nullptr, nullptr, nullptr, nullptr), 1e-2);
}

TEST_F(LossTest, NormalConsistencyGradient) {
  const splat::AffineCamera camera =
      ObliqueCamera(Uniform(45, 75), Uniform(-180, 180), Uniform(0.8, 1.6), Uniform(-0.2, 0.2), kW, kH);
  ImageD altitude(1, kH, kW);
  const double fx = Uniform(0.2, 0.4), fy = Uniform(0.2, 0.4);
  for (int row = 0; row < kH; ++row) {
    for (int col = 0; col < kW; ++col) {
      altitude.at(0, row, col) =
          3 * std::sin(fx * col + 0.5 * fy * row) + 2 * std::cos(fy * row) + Uniform(-0.2, 0.2);
    }
  }
  ImageD alpha = Random(1, kH, kW, 0.2, 1.0), blend(3, kH, kW);
  const Eigen::Vector3d d = camera.ViewDirection();
  for (int row = 0; row < kH; ++row) {
    for (int col = 0; col < kW; ++col) {
      Eigen::Vector3d n(Uniform(-0.5, 0.5), Uniform(-0.5, 0.5), 1.0);
      n.normalize();
      if (n.dot(d) > 0) n = -n;
      n *= alpha.at(0, row, col) * Uniform(0.7, 1.0);  // a blend of several normals is shorter than alpha
      for (int k = 0; k < 3; ++k) blend.at(k, row, col) = n[k];
    }
  }
  const ImageD mask = RandomMask(kH, kW);
  ImageD g_n, g_a, g_alt;
  NormalConsistencyLoss(blend, alpha, altitude, camera, &mask, &g_n, &g_a, &g_alt);
  const auto loss = [&] {
    return NormalConsistencyLoss(blend, alpha, altitude, camera, &mask, nullptr, nullptr, nullptr);
  };
  ExpectGradMatches("NormalConsistency normal", &blend, g_n, loss);
  ExpectGradMatches("NormalConsistency alpha", &alpha, g_a, loss);
  ExpectGradMatches("NormalConsistency altitude", &altitude, g_alt, loss);
}

// Normal consistency on the surface altitude blend / alpha (what the trainer feeds it): gradients through
// SurfaceAltitude reach the raw blend and alpha.
TEST_F(LossTest, NormalConsistencyOnSurfaceAltitudeGradient) {
  const splat::AffineCamera camera =
      ObliqueCamera(Uniform(45, 75), Uniform(-180, 180), Uniform(0.8, 1.6), Uniform(-0.2, 0.2), kW, kH);
  ImageD alpha = Random(1, kH, kW, 0.2, 1.0), raw(1, kH, kW), blend(3, kH, kW);
  const double fx = Uniform(0.2, 0.4), fy = Uniform(0.2, 0.4);
  for (int row = 0; row < kH; ++row) {
    for (int col = 0; col < kW; ++col) {
      raw.at(0, row, col) = alpha.at(0, row, col) * (3 * std::sin(fx * col + 0.5 * fy * row) +
                                                     2 * std::cos(fy * row) + Uniform(-0.2, 0.2));
    }
  }
  const Eigen::Vector3d d = camera.ViewDirection();
  for (int row = 0; row < kH; ++row) {
    for (int col = 0; col < kW; ++col) {
      Eigen::Vector3d n(Uniform(-0.5, 0.5), Uniform(-0.5, 0.5), 1.0);
      n.normalize();
      if (n.dot(d) > 0) n = -n;
      n *= alpha.at(0, row, col) * Uniform(0.7, 1.0);
      for (int k = 0; k < 3; ++k) blend.at(k, row, col) = n[k];
    }
  }
  const ImageD mask = RandomMask(kH, kW);
  const auto loss = [&] {
    return NormalConsistencyLoss(blend, alpha, SurfaceAltitude(raw, alpha), camera, &mask, nullptr, nullptr,
                                 nullptr);
  };
  const ImageD surface = SurfaceAltitude(raw, alpha);
  ImageD g_n, g_a, g_alt;
  NormalConsistencyLoss(blend, alpha, surface, camera, &mask, &g_n, &g_a, &g_alt);
  ImageD g_raw(1, kH, kW);
  SurfaceAltitudeBackward(surface, alpha, g_alt, &g_raw, &g_a);
  ExpectGradMatches("SurfaceAltitude raw blend", &raw, g_raw, loss);
  ExpectGradMatches("SurfaceAltitude alpha", &alpha, g_a, loss);
}

TEST_F(LossTest, NormalConsistencyThinImages) {
  // One row or column: the missing direction has a zero difference (flat that way), still no NaN.
  const splat::AffineCamera camera = ObliqueCamera(60, 20, 1.0, 0.0, kW, 1);
  ImageD altitude = Random(1, 1, kW, 0, 3), alpha(1, 1, kW, 1.0), blend(3, 1, kW, 0.0);
  std::fill_n(blend.data.begin() + 2 * kW, kW, 1.0);
  ImageD g_alt;
  const double value = NormalConsistencyLoss(blend, alpha, altitude, camera, nullptr, nullptr, nullptr, &g_alt);
  EXPECT_TRUE(std::isfinite(value));
  ExpectGradMatches("thin altitude", &altitude, g_alt, [&] {
    return NormalConsistencyLoss(blend, alpha, altitude, camera, nullptr, nullptr, nullptr, nullptr);
  });
}

TEST_F(LossTest, NormalConsistencyRejectsBadInputs) {
  splat::AffineCamera camera = ObliqueCamera(60, 20, 1.0, 0.0, kW, kH);
  const ImageD altitude(1, kH, kW, 0.0), alpha(1, kH, kW, 1.0), blend(3, kH, kW, 0.0);
  EXPECT_THROW(
      NormalConsistencyLoss(blend, alpha, ImageD(1, kH + 1, kW), camera, nullptr, nullptr, nullptr, nullptr),
      satsplat::Error);
  EXPECT_THROW(
      NormalConsistencyLoss(ImageD(1, kH, kW), alpha, altitude, camera, nullptr, nullptr, nullptr, nullptr),
      satsplat::Error);
  splat::AffineCamera horizontal = ObliqueCamera(0, 20, 1.0, 0.0, kW, kH);  // looks along the ground
  EXPECT_THROW(NormalConsistencyLoss(blend, alpha, altitude, horizontal, nullptr, nullptr, nullptr, nullptr),
               satsplat::Error);
}

// ---- Degenerate inputs, conventions ---------------------------------------------------------------------------

TEST_F(LossTest, AllMaskedGivesZeroAndZeroGradients) {
  const ImageD a = Random(kC, kH, kW, 0, 1), b = Random(kC, kH, kW, 0, 1), none(1, kH, kW, 0.0);
  const ImageD a1 = Random(1, kH, kW, 0, 1), b1 = Random(1, kH, kW, 0, 1);
  ImageD grad(2, 2, 2, 7.0);  // junk of the wrong shape: overwritten
  EXPECT_EQ(L1Loss(a, b, &none, &grad), 0.0);
  EXPECT_TRUE(AllZero(grad));
  EXPECT_EQ(grad.data.size(), a.data.size());
  EXPECT_EQ(SsimLoss(a, b, &none, &grad), 0.0);
  EXPECT_TRUE(AllZero(grad));
  EXPECT_EQ(ImageLoss(a, b, &none, kLambdaSsim, &grad), 0.0);
  EXPECT_TRUE(AllZero(grad));
  EXPECT_EQ(ShadowEntropyLoss(a1, &none, &grad), 0.0);
  EXPECT_TRUE(AllZero(grad));
  EXPECT_EQ(DistortionLoss(a1, &none, &grad), 0.0);
  EXPECT_TRUE(AllZero(grad));
  EXPECT_EQ(PearsonDepthLoss(a1, b1, &none, &grad), 1.0);
  EXPECT_TRUE(AllZero(grad));
  const splat::AffineCamera camera = ObliqueCamera(60, 20, 1.0, 0.0, kW, kH);
  ImageD g_n(1, 1, 1, 3.0), g_a, g_alt;
  EXPECT_EQ(NormalConsistencyLoss(Random(3, kH, kW, -1, 1), a1, b1, camera, &none, &g_n, &g_a, &g_alt), 0.0);
  EXPECT_TRUE(AllZero(g_n) && AllZero(g_a) && AllZero(g_alt));
  EXPECT_EQ(g_n.channels, 3);
}

TEST_F(LossTest, GradientsAreOverwrittenNotAccumulated) {
  const ImageD a = Random(kC, kH, kW, 0, 1), b = Random(kC, kH, kW, 0, 1);
  ImageD fresh, reused = Random(kC, kH, kW, -5, 5);
  SsimLoss(a, b, nullptr, &fresh);
  SsimLoss(a, b, nullptr, &reused);
  EXPECT_EQ(fresh.data, reused.data);
}

TEST_F(LossTest, ShapeMismatchThrows) {
  const ImageD a(3, 4, 5), b(3, 4, 6), mask(1, 5, 4);
  EXPECT_THROW(L1Loss(a, b, nullptr, nullptr), satsplat::Error);
  EXPECT_THROW(SsimLoss(a, a, &mask, nullptr), satsplat::Error);
  EXPECT_THROW(PearsonDepthLoss(a, a, nullptr, nullptr), satsplat::Error);  // single-channel only
  EXPECT_THROW(ShadowEntropyLoss(ImageD(), nullptr, nullptr), satsplat::Error);
}

Image<float> ToFloat(const ImageD& image) {
  Image<float> out(image.channels, image.height, image.width);
  std::transform(image.data.begin(), image.data.end(), out.data.begin(),
                 [](double v) { return static_cast<float>(v); });
  return out;
}

// The float instantiations compute the same functions (the training loop runs in float).
TEST_F(LossTest, FloatMatchesDouble) {
  const ImageD a = Random(kC, kH, kW, 0, 1), b = Random(kC, kH, kW, 0, 1), mask = RandomMask(kH, kW);
  const ImageD v = Random(1, kH, kW, 0.05, 0.95), depth = Random(1, kH, kW, 5, 9), mono = Random(1, kH, kW, 0, 1);
  const Image<float> af = ToFloat(a), bf = ToFloat(b), mf = ToFloat(mask), vf = ToFloat(v);
  EXPECT_NEAR(ImageLoss(af, bf, &mf, kLambdaSsim, nullptr), ImageLoss(a, b, &mask, kLambdaSsim, nullptr), 1e-5);
  EXPECT_NEAR(ShadowEntropyLoss(vf, &mf, nullptr), ShadowEntropyLoss(v, &mask, nullptr), 1e-5);
  EXPECT_NEAR(DistortionLoss(vf, &mf, nullptr), DistortionLoss(v, &mask, nullptr), 1e-5);
  EXPECT_NEAR(PearsonDepthLoss(ToFloat(depth), ToFloat(mono), &mf, nullptr),
              PearsonDepthLoss(depth, mono, &mask, nullptr), 1e-4);
  const splat::AffineCamera camera = ObliqueCamera(60, 20, 1.0, 0.1, kW, kH);
  const ImageD blend = Random(3, kH, kW, -0.5, 0.5), alpha = Random(1, kH, kW, 0, 1);
  Image<float> g_alt;
  EXPECT_NEAR(
      NormalConsistencyLoss(ToFloat(blend), ToFloat(alpha), ToFloat(depth), camera, &mf, nullptr, nullptr, &g_alt),
      NormalConsistencyLoss(blend, alpha, depth, camera, &mask, nullptr, nullptr, nullptr), 1e-5);
  Eigen::VectorXf logits = Eigen::VectorXf::LinSpaced(9, -4.0f, 4.0f);
  EXPECT_NEAR(OpacityEntropyLoss<float>(logits, nullptr),
              OpacityEntropyLoss<double>(logits.cast<double>(), nullptr), 1e-6);
}

TEST(LossWeights, PaperDefaultsAndCheck) {
  const LossWeights w;
  EXPECT_EQ(w.img, 1.0);
  EXPECT_EQ(w.depth, 0.05);
  EXPECT_EQ(w.ssim, 0.2);
  EXPECT_EQ(w.ent, 0.05);
  EXPECT_EQ(w.shadow, 0.01);
  EXPECT_EQ(w.norm, 0.05);
  EXPECT_EQ(w.dist, 0.05);
  EXPECT_EQ(w.refine_dist, 0.05);
  EXPECT_EQ(w.refine_norm, 0.05);
  EXPECT_EQ(w.refine_ent, 0.05);
  EXPECT_NO_THROW(w.Check());
  LossWeights bad = w;
  bad.shadow = -0.01;
  EXPECT_THROW(bad.Check(), satsplat::Error);
  bad = w;
  bad.ssim = 1.2;
  EXPECT_THROW(bad.Check(), satsplat::Error);
  bad = w;
  bad.refine_norm = std::nan("");
  EXPECT_THROW(bad.Check(), satsplat::Error);
}

}  // namespace
}  // namespace satsplat::optim
