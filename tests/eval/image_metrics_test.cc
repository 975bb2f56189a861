#include "eval/image_metrics.h"

#include <gtest/gtest.h>

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <limits>
#include <random>

#include "test_main.h"
#include "util/error.h"

namespace satsplat::eval {
namespace {

constexpr float kNaN = std::numeric_limits<float>::quiet_NaN();

// Smooth random texture on [0.1, 0.9]: uniform noise box-blurred twice (radius `blur`), stretched.
io::Image Texture(int w, int h, int bands, std::uint64_t seed, int blur = 2) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  io::Image img(w, h, bands);
  for (int b = 0; b < bands; ++b) {
    std::vector<double> v(static_cast<std::size_t>(w) * h);
    for (double& x : v) x = u(rng);
    for (int pass = 0; pass < 2; ++pass) {
      std::vector<double> t(v.size());
      for (int r = 0; r < h; ++r)
        for (int c = 0; c < w; ++c) {
          double s = 0;
          int n = 0;
          for (int d = -blur; d <= blur; ++d) {
            const int cc = pass == 0 ? c + d : c, rr = pass == 0 ? r : r + d;
            if (cc < 0 || cc >= w || rr < 0 || rr >= h) continue;
            s += v[static_cast<std::size_t>(rr) * w + cc];
            ++n;
          }
          t[static_cast<std::size_t>(r) * w + c] = s / n;
        }
      v = t;
    }
    const auto [lo, hi] = std::minmax_element(v.begin(), v.end());
    for (std::size_t i = 0; i < v.size(); ++i)
      img.plane(b)[i] = static_cast<float>(0.1 + 0.8 * (v[i] - *lo) / (*hi - *lo));
  }
  return img;
}

// The w x h window at (col0, row0) of `img`.
io::Image Crop(const io::Image& img, int col0, int row0, int w, int h) {
  io::Image out(w, h, img.bands);
  for (int b = 0; b < img.bands; ++b)
    for (int r = 0; r < h; ++r)
      for (int c = 0; c < w; ++c) out.at(b, r, c) = img.at(b, row0 + r, col0 + c);
  return out;
}

io::Image Constant(int w, int h, int bands, float v) { return io::Image(w, h, bands, v); }

TEST(ImageMetrics, PsnrOfKnownPairsIsTheFormula) {
  // Constants 0.5 and 0.25: MSE = 1/16, PSNR = 10 log10(16).
  EXPECT_NEAR(Psnr(Constant(8, 6, 3, 0.25f), Constant(8, 6, 3, 0.5f), {}), 10 * std::log10(16.0), 1e-12);
  // A constant offset of 0.125 (exact in float) on a texture: MSE = 1/64.
  const io::Image ref = Texture(32, 24, 3, satsplat::testing::TestSeed());
  io::Image pred = ref;
  for (float& v : pred.data) v = static_cast<float>(std::ldexp(std::round(std::ldexp(v, 10)), -10));  // on 2^-10
  io::Image shifted = pred;
  for (float& v : shifted.data) v += 0.125f;
  EXPECT_NEAR(Psnr(shifted, pred, {}), 10 * std::log10(64.0), 1e-9);
  // Peak 255 for 8-bit values: 10 log10(255^2 / 100) for a difference of 10 everywhere.
  EXPECT_NEAR(Psnr(Constant(4, 4, 1, 110.f), Constant(4, 4, 1, 100.f), {}, 255.0), 10 * std::log10(650.25), 1e-12);
  EXPECT_EQ(Psnr(ref, ref, {}), std::numeric_limits<double>::infinity());
}

TEST(ImageMetrics, PsnrReadsOnlyTheMask) {
  io::Image pred = Constant(4, 2, 1, 0.25f), ref = Constant(4, 2, 1, 0.5f);
  PixelMask valid(8, 1);
  pred.data[3] = kNaN;
  ref.data[5] = 7.0f;
  valid[3] = valid[5] = 0;
  EXPECT_NEAR(Psnr(pred, ref, valid), 10 * std::log10(16.0), 1e-12);
  EXPECT_THROW(Psnr(pred, ref, PixelMask(8, 0)), Error);
  EXPECT_THROW(Psnr(pred, Constant(4, 3, 1, 0.5f), {}), Error);
  EXPECT_THROW(Psnr(pred, ref, PixelMask(7, 1)), Error);
}

TEST(ImageMetrics, HistogramMatchingOfAMonotoneTransformIsTheReferenceExactly) {
  // Values on 64 levels, so there are many ties; pred = a strictly increasing function of ref.
  io::Image ref = Texture(40, 30, 3, satsplat::testing::TestSeed());
  for (float& v : ref.data) v = std::round(v * 63.f) / 63.f;
  io::Image pred = ref;
  for (float& v : pred.data) v = 0.3f * v * v + 0.05f;
  const io::Image matched = MatchHistograms(pred, ref, {});
  EXPECT_EQ(matched.data, ref.data);
  EXPECT_EQ(PsnrAfterHistogramMatching(pred, ref, {}), std::numeric_limits<double>::infinity());
  EXPECT_LT(Psnr(pred, ref, {}), 20.0);
}

TEST(ImageMetrics, HistogramMatchingOfAPermutedImageReproducesTheReferenceHistogram) {
  io::Image ref = Texture(40, 30, 2, satsplat::testing::TestSeed());
  for (float& v : ref.data) v = std::round(v * 31.f) / 31.f;
  // pred: the reference's pixels shuffled, then darkened (a monotone change of the shuffled image).
  std::mt19937_64 rng(satsplat::testing::TestSeed());
  io::Image permuted = ref;
  for (int b = 0; b < ref.bands; ++b) std::shuffle(permuted.plane(b), permuted.plane(b) + 40 * 30, rng);
  io::Image pred = permuted;
  for (float& v : pred.data) v = 0.5f * v;
  // Matching undoes the darkening exactly: the shuffled reference, whose histogram is the reference's.
  EXPECT_EQ(MatchHistograms(pred, ref, {}).data, permuted.data);
  EXPECT_EQ(MatchHistograms(permuted, ref, {}).data, permuted.data);
}

TEST(ImageMetrics, HistogramMatchingWithUnequalCountsUsesTheInverseCdf) {
  // Ranks 1..4 of the prediction take the reference's sorted values {0.2, 0.2, 0.9, 0.9}, ties included.
  io::Image pred(4, 1, 1), ref(4, 1, 1);
  pred.data = {0.4f, 0.1f, 0.3f, 0.2f};
  ref.data = {0.9f, 0.2f, 0.2f, 0.9f};
  const io::Image matched = MatchHistograms(pred, ref, {});
  EXPECT_EQ(matched.data, (std::vector<float>{0.9f, 0.2f, 0.9f, 0.2f}));
  // Outside the mask pixels are copied; NaN there is never read.
  pred.data[1] = kNaN;
  const io::Image masked = MatchHistograms(pred, ref, PixelMask{1, 0, 1, 1});
  EXPECT_TRUE(std::isnan(masked.data[1]));
  // Valid ranks 3 (0.4), 2 (0.3), 1 (0.2) of 3 against ref {0.9, 0.2, 0.9} sorted {0.2, 0.9, 0.9}.
  EXPECT_EQ(masked.data[0], 0.9f);
  EXPECT_EQ(masked.data[2], 0.9f);
  EXPECT_EQ(masked.data[3], 0.2f);
}

TEST(ImageMetrics, SsimOfIdenticalImagesIsOneAndOfConstantsTheLuminanceTerm) {
  const io::Image img = Texture(48, 40, 3, satsplat::testing::TestSeed());
  EXPECT_NEAR(Ssim(img, img, {}), 1.0, 1e-12);
  // Constant a against b: sigma = 0, so SSIM = (2ab + C1) / (a^2 + b^2 + C1) with C1 = (0.01)^2.
  const double a = 0.25, b = 0.5, c1 = 1e-4;
  EXPECT_NEAR(Ssim(Constant(20, 20, 1, 0.25f), Constant(20, 20, 1, 0.5f), {}),
              (2 * a * b + c1) / (a * a + b * b + c1), 1e-12);
  // Too small for one 11 x 11 window.
  EXPECT_TRUE(std::isnan(Ssim(Constant(10, 30, 1, 0.5f), Constant(10, 30, 1, 0.5f), {})));
}

TEST(ImageMetrics, SsimEqualsThePlainPerWindowReference) {
  const std::uint64_t seed = satsplat::testing::TestSeed();
  const io::Image ref = Texture(45, 37, 3, seed);
  io::Image pred = Texture(45, 37, 3, seed + 1);
  for (std::size_t i = 0; i < pred.data.size(); ++i)
    pred.data[i] = 0.6f * ref.data[i] + 0.4f * pred.data[i] + 0.03f;
  EXPECT_NEAR(Ssim(pred, ref, {}), SsimReference(pred, ref, {}), 1e-12);
  // With holes of nodata (NaN in the prediction under the hole): only windows clear of them count.
  PixelMask valid(45 * 37, 1);
  for (int r = 10; r < 14; ++r)
    for (int c = 20; c < 30; ++c) {
      valid[static_cast<std::size_t>(r) * 45 + c] = 0;
      for (int b = 0; b < 3; ++b) pred.at(b, r, c) = kNaN;
    }
  const double masked = Ssim(pred, ref, valid);
  EXPECT_TRUE(std::isfinite(masked));
  EXPECT_NEAR(masked, SsimReference(pred, ref, valid), 1e-12);
  EXPECT_LT(masked, 1.0);
  SsimOptions other;
  other.window_radius = 3;
  other.sigma_px = 1.0;
  EXPECT_NEAR(Ssim(pred, ref, valid, other), SsimReference(pred, ref, valid, other), 1e-12);
}

TEST(ImageMetrics, CwSsimIsOneForIdenticalImagesAndFallsWithShift) {
  const int n = 96, pad = 12;
  const io::Image big = Texture(n + 2 * pad, n + 2 * pad, 1, satsplat::testing::TestSeed(), 1);
  const io::Image ref = Crop(big, pad, pad, n, n);
  EXPECT_NEAR(CwSsim(ref, ref, {}), 1.0, 1e-12);
  std::vector<double> cw, ssim;
  for (const int s : {0, 1, 2, 4, 8}) {
    const io::Image moved = Crop(big, pad + s, pad, n, n);
    cw.push_back(CwSsim(moved, ref, {}));
    ssim.push_back(Ssim(moved, ref, {}));
  }
  for (std::size_t i = 1; i < cw.size(); ++i) EXPECT_LT(cw[i], cw[i - 1]) << "shift index " << i;
  // More robust to a one-pixel translation than SSIM.
  EXPECT_LT(1.0 - cw[1], 1.0 - ssim[1]);
  EXPECT_GT(cw[1], 0.8);
}

TEST(ImageMetrics, CwSsimIgnoresBrightnessButNotBlur) {
  const io::Image ref = Texture(80, 72, 2, satsplat::testing::TestSeed(), 1);
  io::Image brighter = ref;
  for (float& v : brighter.data) v += 0.1f;
  EXPECT_GT(CwSsim(brighter, ref, {}), 0.999);
  EXPECT_LT(Ssim(brighter, ref, {}), 0.99);
  io::Image blurred = ref;
  for (int b = 0; b < ref.bands; ++b)
    for (int r = 0; r < ref.height; ++r)
      for (int c = 0; c < ref.width; ++c) {
        double s = 0;
        int k = 0;
        for (int d = -2; d <= 2; ++d)
          for (int e = -2; e <= 2; ++e) {
            const int rr = std::clamp(r + d, 0, ref.height - 1), cc = std::clamp(c + e, 0, ref.width - 1);
            s += ref.at(b, rr, cc);
            ++k;
          }
        blurred.at(b, r, c) = static_cast<float>(s / k);
      }
  EXPECT_LT(CwSsim(blurred, ref, {}), 0.9);
}

TEST(ImageMetrics, CwSsimReadsOnlyTheMask) {
  const io::Image ref = Texture(80, 80, 1, satsplat::testing::TestSeed(), 1);
  io::Image pred = ref;
  PixelMask valid(80 * 80, 1);
  for (int r = 0; r < 80; ++r)
    for (int c = 60; c < 80; ++c) {
      valid[static_cast<std::size_t>(r) * 80 + c] = 0;
      pred.at(0, r, c) = kNaN;
    }
  EXPECT_NEAR(CwSsim(pred, ref, valid), 1.0, 1e-12);
  // Nothing left: NaN, not a number made of nodata.
  EXPECT_TRUE(std::isnan(CwSsim(Constant(12, 12, 1, 0.5f), Constant(12, 12, 1, 0.5f), {})));
}

TEST(ImageMetrics, CwSsimEqualsThePlainReference) {
  const std::uint64_t seed = satsplat::testing::TestSeed();
  const io::Image ref = Texture(90, 77, 2, seed, 1);
  io::Image pred = Texture(90, 77, 2, seed + 1, 1);
  for (std::size_t i = 0; i < pred.data.size(); ++i) pred.data[i] = 0.7f * ref.data[i] + 0.3f * pred.data[i];
  EXPECT_NEAR(CwSsim(pred, ref, {}), CwSsimReference(pred, ref, {}), 1e-12);
  PixelMask valid(90 * 77, 1);
  for (int r = 30; r < 40; ++r)
    for (int c = 5; c < 50; ++c) {
      valid[static_cast<std::size_t>(r) * 90 + c] = 0;
      pred.at(0, r, c) = kNaN;
    }
  CwSsimOptions other;
  other.levels = 2;
  other.orientations = 5;
  other.window = 5;
  EXPECT_NEAR(CwSsim(pred, ref, valid), CwSsimReference(pred, ref, valid), 1e-12);
  EXPECT_NEAR(CwSsim(pred, ref, valid, other), CwSsimReference(pred, ref, valid, other), 1e-12);
}

// CW-SSIM per level: the plain reference's figures, 1 and 1 for identical images, the overall index as the mean
// of one channel's levels, and for a contrast scaled by a the energy ratio a^2 at every level (the filters are
// linear and zero-mean) and the index 2 a / (1 + a^2), the bound that a lost contrast sets.
TEST(ImageMetrics, CwSsimLevelsReportTheIndexAndTheEnergyRatioPerScale) {
  const std::uint64_t seed = satsplat::testing::TestSeed();
  const io::Image ref = Texture(96, 90, 1, seed, 1);
  // K negligible, so that the index is the energies' bound exactly; levels too small for a window are NaN.
  CwSsimOptions o;
  o.k = 1e-12;
  const std::vector<CwSsimLevelScore> same = CwSsimLevels(ref, ref, {}, o);
  ASSERT_EQ(same.size(), std::size_t(kCwSsimLevels));
  int scored = 0;
  for (const CwSsimLevelScore& l : same) {
    if (std::isnan(l.index)) continue;
    ++scored;
    EXPECT_NEAR(l.index, 1.0, 1e-9);
    EXPECT_NEAR(l.energy_ratio, 1.0, 1e-12);
  }
  EXPECT_GE(scored, 2);
  io::Image flat = ref;
  const double a = 0.5;
  for (float& v : flat.data) v = float(0.4 + a * (v - 0.4));
  const std::vector<CwSsimLevelScore> levels = CwSsimLevels(flat, ref, {}, o);
  double mean_index = 0;
  for (const CwSsimLevelScore& l : levels) {
    if (std::isnan(l.index)) continue;
    EXPECT_NEAR(l.energy_ratio, a * a, 1e-5);
    EXPECT_NEAR(l.index, 2 * a / (1 + a * a), 1e-5);
    mean_index += l.index / double(scored);
  }
  EXPECT_NEAR(mean_index, CwSsim(flat, ref, {}, o), 1e-9);  // one channel, equal bands per level
  // The plain reference, on a mixed pair with a mask.
  io::Image pred = Texture(96, 90, 1, seed + 1, 1);
  for (std::size_t i = 0; i < pred.data.size(); ++i) pred.data[i] = 0.6f * ref.data[i] + 0.4f * pred.data[i];
  PixelMask valid(96 * 90, 1);
  for (int r = 20; r < 30; ++r)
    for (int c = 10; c < 60; ++c) valid[static_cast<std::size_t>(r) * 96 + c] = 0;
  const auto fast = CwSsimLevels(pred, ref, valid), plain = CwSsimLevelsReference(pred, ref, valid);
  ASSERT_EQ(fast.size(), plain.size());
  for (std::size_t l = 0; l < fast.size(); ++l) {
    EXPECT_EQ(std::isnan(fast[l].index), std::isnan(plain[l].index)) << l;
    if (std::isnan(plain[l].index)) continue;
    EXPECT_NEAR(fast[l].index, plain[l].index, 1e-12) << l;
    EXPECT_NEAR(fast[l].energy_ratio, plain[l].energy_ratio, 1e-10) << l;
  }
  // A level too small for one window: NaN, not a score.
  CwSsimOptions deep;
  deep.levels = 8;
  EXPECT_TRUE(std::isnan(CwSsimLevels(ref, ref, {}, deep).back().index));
}

// n samples in d dimensions whose sample mean and covariance (divisor n - 1) are exactly mean and cov.
Eigen::MatrixXd SamplesWith(const Eigen::VectorXd& mean, const Eigen::MatrixXd& cov, int n, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> g;
  const Eigen::Index d = mean.size();
  Eigen::MatrixXd z(n, d);
  for (Eigen::Index i = 0; i < z.size(); ++i) z.data()[i] = g(rng);
  z = z.rowwise() - z.colwise().mean();
  const Eigen::MatrixXd s = z.transpose() * z / (n - 1);
  const Eigen::MatrixXd white = z * Eigen::MatrixXd(s.llt().matrixU()).inverse();  // sample cov = I
  return (white * Eigen::MatrixXd(cov.llt().matrixU())).rowwise() + mean.transpose();
}

TEST(ImageMetrics, FrechetDistanceOfSamplesIsTheClosedFormula) {
  const std::uint64_t seed = satsplat::testing::TestSeed();
  // Diagonal covariances: |mu1 - mu2|^2 + sum (sqrt(a_i) - sqrt(b_i))^2.
  Eigen::VectorXd m1(3), m2(3), a(3), b(3);
  m1 << 0.0, 1.0, -2.0;
  m2 << 0.5, 1.0, 0.0;
  a << 1.0, 4.0, 0.25;
  b << 9.0, 1.0, 0.25;
  const Eigen::MatrixXd x = SamplesWith(m1, a.asDiagonal(), 50, seed);
  const Eigen::MatrixXd y = SamplesWith(m2, b.asDiagonal(), 70, seed + 1);
  const GaussianFit fx = FitGaussian(x);
  EXPECT_LT((fx.mean - m1).norm(), 1e-10);
  EXPECT_LT((fx.covariance - Eigen::MatrixXd(a.asDiagonal())).norm(), 1e-10);
  const double diag = (m1 - m2).squaredNorm() + (a.cwiseSqrt() - b.cwiseSqrt()).squaredNorm();
  EXPECT_NEAR(FrechetDistance(x, y), diag, 1e-9);
  EXPECT_NEAR(diag, 4.25 + 4.0 + 1.0, 1e-12);
  // Full covariances: S2 = c S1 gives (1 + c - 2 sqrt(c)) tr(S1) + |dmu|^2.
  Eigen::MatrixXd s1(3, 3);
  s1 << 2.0, 0.6, -0.3, 0.6, 1.0, 0.2, -0.3, 0.2, 0.5;
  const double c = 2.25;
  const Eigen::MatrixXd x1 = SamplesWith(m1, s1, 40, seed + 2), y1 = SamplesWith(m2, c * s1, 40, seed + 3);
  EXPECT_NEAR(FrechetDistance(x1, y1), (m1 - m2).squaredNorm() + (1 + c - 2 * std::sqrt(c)) * s1.trace(), 1e-9);
  // Non-commuting covariances: tr((S1 S2)^(1/2)) = sum of the square roots of the eigenvalues of S1 S2.
  Eigen::MatrixXd s2(3, 3);
  s2 << 1.0, -0.4, 0.0, -0.4, 3.0, 0.9, 0.0, 0.9, 0.7;
  const Eigen::VectorXcd ev = (s1 * s2).eigenvalues();
  double tr_sqrt = 0;
  for (Eigen::Index i = 0; i < ev.size(); ++i) tr_sqrt += std::sqrt(ev(i).real());
  const GaussianFit g1{m1, s1}, g2{m2, s2};
  EXPECT_NEAR(FrechetDistance(g1, g2), (m1 - m2).squaredNorm() + s1.trace() + s2.trace() - 2 * tr_sqrt, 1e-10);
  // Identical sets; fewer samples than dimensions (singular covariances) need no regularisation.
  EXPECT_NEAR(FrechetDistance(x1, x1), 0.0, 1e-9);
  const Eigen::MatrixXd few = Eigen::MatrixXd::Random(5, 16);
  EXPECT_NEAR(FrechetDistance(few, few), 0.0, 1e-9);
  EXPECT_THROW(FrechetDistance(x, Eigen::MatrixXd::Zero(5, 4)), Error);
  EXPECT_THROW(FitGaussian(Eigen::MatrixXd::Zero(1, 3)), Error);
}

TEST(ImageMetrics, MmdIsZeroForIdenticalSetsAndPositiveForShiftedOnes) {
  std::mt19937_64 rng(satsplat::testing::TestSeed());
  std::normal_distribution<double> g;
  Eigen::MatrixXd x(30, 8);
  for (Eigen::Index i = 0; i < x.size(); ++i) x.data()[i] = g(rng);
  EXPECT_NEAR(Mmd(x, x), 0.0, 1e-12);
  const Eigen::MatrixXd shifted = (x.array() + 3.0).matrix();
  const double d = Mmd(shifted, x);
  EXPECT_GT(d, 1.0);
  EXPECT_GT(Mmd((x.array() + 6.0).matrix(), x), d);
  EXPECT_NEAR(d, MmdReference(shifted, x), 1e-9);
  MmdOptions unbiased;
  unbiased.estimator = MmdEstimator::kUnbiased;
  Eigen::MatrixXd y(20, 8);
  for (Eigen::Index i = 0; i < y.size(); ++i) y.data()[i] = g(rng) + 0.5;
  EXPECT_NEAR(Mmd(x, y, unbiased), MmdReference(x, y, unbiased), 1e-9);
  EXPECT_NEAR(Mmd(x, y), MmdReference(x, y), 1e-9);
  EXPECT_THROW(Mmd(x, Eigen::MatrixXd::Zero(4, 7)), Error);
  EXPECT_THROW(Mmd(x, Eigen::MatrixXd::Zero(1, 8), unbiased), Error);
}

TEST(ImageMetrics, MmdOfSmallSetsIsComputedByHand) {
  // x = {0, 3}, y = {4} in one dimension; k(d) = exp(-d^2 / 200) for CMMD's sigma = 10.
  Eigen::MatrixXd x(2, 1), y(1, 1);
  x << 0.0, 3.0;
  y << 4.0;
  auto k = [](double dist) { return std::exp(-dist * dist / 200.0); };
  const double kxx = (2 * k(0) + 2 * k(3)) / 4, kyy = k(0), kxy = (k(4) + k(1)) / 2;
  EXPECT_NEAR(Mmd(x, y), 1000.0 * (kxx + kyy - 2 * kxy), 1e-12);
  // Unbiased: the off-diagonal mean of Kxx and Kyy, here with y = {4, -1}.
  Eigen::MatrixXd y2(2, 1);
  y2 << 4.0, -1.0;
  MmdOptions unbiased;
  unbiased.estimator = MmdEstimator::kUnbiased;
  const double kxy2 = (k(4) + k(1) + k(1) + k(4)) / 4;
  EXPECT_NEAR(Mmd(x, y2, unbiased), 1000.0 * (k(3) + k(5) - 2 * kxy2), 1e-12);
}

TEST(ImageMetrics, ScoreImageGathersTheMetrics) {
  const io::Image ref = Texture(64, 64, 3, satsplat::testing::TestSeed());
  io::Image pred = ref;
  for (float& v : pred.data) v = 0.8f * v + 0.05f;
  PixelMask valid(64 * 64, 1);
  valid[0] = 0;
  const ImageScores s = ScoreImage(pred, ref, valid);
  EXPECT_EQ(s.valid_pixels, 64 * 64 - 1);
  EXPECT_DOUBLE_EQ(s.psnr_db, Psnr(pred, ref, valid));
  EXPECT_GT(s.psnr_hist_db, s.psnr_db + 10);  // a monotone change, nearly undone
  EXPECT_DOUBLE_EQ(s.ssim, Ssim(pred, ref, valid));
  EXPECT_DOUBLE_EQ(s.cw_ssim, CwSsim(pred, ref, valid));
  ImageMetricOptions bad;
  bad.cw_ssim.window = 4;
  EXPECT_THROW(ScoreImage(pred, ref, valid, bad), Error);
}

}  // namespace
}  // namespace satsplat::eval
