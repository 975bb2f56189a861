#pragma once
// The paper's image metrics (section "Evaluation metrics"; docs/eval.md, "Image evaluation"): PSNR, PSNR after
// histogram matching, SSIM, CW-SSIM (eq. cw_ssim) between a predicted and a reference image, and the two
// distribution distances over sets of image embeddings: the Frechet distance (FID-CLIP) and CMMD's MMD.
//
// Images are io::Image planes (band after band, each row-major) with values on [0, 1] (the command's readers
// scale 8-bit by 255 and 16-bit by 65535). A PixelMask (width * height, 1 = valid) marks the pixels valid in
// both images; an empty mask means every pixel is valid. Pixels outside the mask are never read, so they may
// hold NaN. Each function has a plain reference beside its fast path where the fast path is not obvious
// (tests/eval/image_metrics_test.cc compares them).

#include <Eigen/Core>
#include <cstdint>
#include <limits>
#include <vector>

#include "io/raster.h"

namespace satsplat::eval {

using PixelMask = std::vector<std::uint8_t>;

// PSNR peak for images on [0, 1]: the dynamic range L of Huynh-Thu & Ghanbari 2008, PSNR = 10 log10(L^2 / MSE).
inline constexpr double kUnitPeak = 1.0;

// SSIM (Wang, Bovik, Sheikh & Simoncelli 2004, "Image quality assessment: from error visibility to structural
// similarity", section III-C and their reference ssim_index.m): an 11 x 11 circular-symmetric Gaussian window of
// standard deviation 1.5 px, C1 = (K1 L)^2 and C2 = (K2 L)^2 with K1 = 0.01, K2 = 0.03.
inline constexpr int kSsimWindowRadius = 5;  // 11 x 11
inline constexpr double kSsimSigmaPx = 1.5;
inline constexpr double kSsimK1 = 0.01;
inline constexpr double kSsimK2 = 0.03;

// CW-SSIM (Sampat, Wang, Gupta, Bovik & Markey 2009, "Complex wavelet structural similarity", eq. 3 = the
// paper's eq. cw_ssim). The paper and Sampat et al. leave the complex wavelet open (Sampat used a complex
// steerable pyramid); satsplat's is a pyramid of complex Gabor filters, documented in docs/eval.md:
// - levels: the image and kCwSsimLevels - 1 octaves below it (5-tap binomial blur [1 4 6 4 1] / 16, every
//   second pixel: Burt & Adelson 1983), so the bands cover wavelengths of about 3 to 45 px of the input;
// - at each level kCwSsimOrientations complex Gabor filters (isotropic Gaussian envelope, carrier at angles
//   k pi / O; the half-plane suffices, as the filter at angle + pi gives the conjugate response of a real image)
//   at kCwSsimFrequency cycles per pixel, one octave of bandwidth (sigma = 0.5622 / f, Daugman's half-amplitude
//   relation), made zero-mean (the DC response of the envelope is removed), so the index ignores brightness;
// - the index of eq. 3 in every kCwSsimWindow x kCwSsimWindow window of coefficients (uniform weights, Sampat's
//   7 x 7 window), averaged over the valid windows of each band, then over the bands;
// - K = kCwSsimK. Filters are normalised so a unit sinusoid at the centre frequency gives |c| = 1/2, and the
//   sums of eq. 3 are window means, so K compares with mean |c|^2. Sampat et al. give no value for images;
//   satsplat takes (0.01 L)^2, the scale of SSIM's C1, for L = 1.
inline constexpr int kCwSsimLevels = 4;
inline constexpr int kCwSsimOrientations = 8;
inline constexpr double kCwSsimFrequency = 0.25;              // cycles / px: a 4 px wavelength at every level
inline constexpr double kCwSsimSigmaTimesFrequency = 0.5622;  // 3 sqrt(2 ln 2) / (2 pi): one octave
// The Gaussian envelope is cut at 3 sigma (99.7 % of its mass; radius 7 px at the default frequency).
inline constexpr double kCwSsimKernelRadiusSigmas = 3.0;
inline constexpr int kCwSsimWindow = 7;
inline constexpr double kCwSsimK = 1e-4;

// CMMD (Jayasumana et al. 2024, "Rethinking FID", section 4, and their code google-research/cmmd distance.py):
// Gaussian RBF kernel k(x, y) = exp(-|x - y|^2 / (2 sigma^2)) with sigma = 10 on L2-normalised CLIP embeddings,
// the MMD^2 multiplied by 1000 "to make the metric more human readable".
inline constexpr double kCmmdSigma = 10.0;
inline constexpr double kCmmdScale = 1000.0;

// The PSNR of pred against ref over the valid pixels of all channels: 10 log10(peak^2 / MSE). +inf when the
// images are equal on the mask. Throws satsplat::Error when the sizes differ or no pixel is valid.
double Psnr(const io::Image& pred, const io::Image& ref, const PixelMask& valid, double peak = kUnitPeak);

// pred's values replaced, channel by channel, by the reference's values of the same rank over the valid pixels
// (exact matching of the empirical CDFs, the inverse CDF of the reference at pred's CDF): a pred value whose
// cumulative count is c (pixels <= it) of n_pred becomes the reference's sorted value number
// ceil(c n_ref / n_pred) - 1 (0-based; n_pred = n_ref on the joint mask), in integer arithmetic. Equal pred values
// stay equal; a strictly increasing function of ref becomes ref exactly, and a permutation of ref's pixels is
// left as it is (its histogram is already the reference's). Pixels outside the mask are copied unchanged.
io::Image MatchHistograms(const io::Image& pred, const io::Image& ref, const PixelMask& valid);

// Psnr(MatchHistograms(pred, ref, valid), ref, valid, peak): the paper's "histogram-matched PSNR".
double PsnrAfterHistogramMatching(const io::Image& pred, const io::Image& ref, const PixelMask& valid,
                                  double peak = kUnitPeak);

struct SsimOptions {
  double data_range = kUnitPeak;  // L
  int window_radius = kSsimWindowRadius;
  double sigma_px = kSsimSigmaPx;
  double k1 = kSsimK1, k2 = kSsimK2;
  void Check() const;
};

// Mean SSIM: the SSIM map at every pixel whose whole window lies inside the image and on valid pixels (the
// "valid" region of ssim_index.m, no padding and no automatic downsampling), averaged, then averaged over the
// channels. Separable Gaussian filtering. NaN when no window is valid; throws when sizes differ.
double Ssim(const io::Image& pred, const io::Image& ref, const PixelMask& valid, const SsimOptions& options = {});
// The same by a direct sum over every window (the reference of the tests; O(window^2) per pixel).
double SsimReference(const io::Image& pred, const io::Image& ref, const PixelMask& valid,
                     const SsimOptions& options = {});

struct CwSsimOptions {
  int levels = kCwSsimLevels;
  int orientations = kCwSsimOrientations;
  double frequency = kCwSsimFrequency;
  double sigma_times_frequency = kCwSsimSigmaTimesFrequency;
  int window = kCwSsimWindow;  // odd
  double k = kCwSsimK;
  void Check() const;
};

// Mean CW-SSIM over bands (level x orientation) and channels, as described above. A coefficient is valid where
// its filter's support lies inside the level and on valid pixels (the mask is eroded down the pyramid); levels
// without a valid window are skipped. NaN when no band has a valid window (under 21 x 21 px at the defaults).
double CwSsim(const io::Image& pred, const io::Image& ref, const PixelMask& valid,
              const CwSsimOptions& options = {});
// The same with the complex filters applied by a plain clamped separable correlation, one orientation after the
// other (the reference of the tests; CwSsim folds the symmetric kernels and runs the orientations in parallel).
double CwSsimReference(const io::Image& pred, const io::Image& ref, const PixelMask& valid,
                       const CwSsimOptions& options = {});

// CW-SSIM per pyramid level (0: full resolution, each next an octave coarser): the index averaged over the
// level's orientations, then over the channels, and the energy ratio, pred's mean |c|^2 over ref's (summed over
// the level's orientations and channels). A ratio below 1 says pred has less contrast than ref at that scale
// (blur, a flatter tone curve), which bounds the index by 2 sqrt(ratio) / (1 + ratio) even where the phases
// agree; a ratio above 1, added detail or noise. NaN for a level too small for one window. The diagnostic of
// `satsplat eval images --cw-ssim-levels` (docs/eval.md).
struct CwSsimLevelScore {
  double index = std::numeric_limits<double>::quiet_NaN();
  double energy_ratio = std::numeric_limits<double>::quiet_NaN();
};
std::vector<CwSsimLevelScore> CwSsimLevels(const io::Image& pred, const io::Image& ref, const PixelMask& valid,
                                           const CwSsimOptions& options = {});
std::vector<CwSsimLevelScore> CwSsimLevelsReference(const io::Image& pred, const io::Image& ref,
                                                    const PixelMask& valid, const CwSsimOptions& options = {});

// Per-image scores of the paper's image metrics.
struct ImageScores {
  double psnr_db = 0;
  double psnr_hist_db = 0;
  double ssim = 0;
  double cw_ssim = 0;
  std::int64_t valid_pixels = 0;
};
struct ImageMetricOptions {
  double peak = kUnitPeak;
  SsimOptions ssim;
  CwSsimOptions cw_ssim;
  void Check() const;
};
ImageScores ScoreImage(const io::Image& pred, const io::Image& ref, const PixelMask& valid,
                       const ImageMetricOptions& options = {});

// A Gaussian fitted to embeddings (rows = samples): the mean and the unbiased sample covariance (divisor N - 1,
// as numpy.cov and pytorch-fid / clean-fid). Throws satsplat::Error with fewer than 2 rows.
struct GaussianFit {
  Eigen::VectorXd mean;
  Eigen::MatrixXd covariance;
};
GaussianFit FitGaussian(const Eigen::MatrixXd& samples);

// Frechet distance between N(mu1, S1) and N(mu2, S2) (Dowson & Landau 1982; FID, Heusel et al. 2017):
//   |mu1 - mu2|^2 + tr(S1 + S2 - 2 (S1 S2)^(1/2)),
// with tr((S1 S2)^(1/2)) = tr((S1^(1/2) S2 S1^(1/2))^(1/2)), both square roots by symmetric eigendecomposition
// (eigenvalues below zero from rounding are taken as zero), so singular covariances (fewer samples than
// dimensions) need no regularisation. Throws when the dimensions differ.
double FrechetDistance(const GaussianFit& a, const GaussianFit& b);
// FrechetDistance(FitGaussian(x), FitGaussian(y)): FID-CLIP on CLIP embeddings (Kynkaanniemi et al. 2023).
double FrechetDistance(const Eigen::MatrixXd& x, const Eigen::MatrixXd& y);

// Which MMD^2 estimator (Gretton et al. 2012, "A kernel two-sample test"). kBiased is eq. 5, the mean of every
// kernel value including k(x_i, x_i), which is what CMMD's code computes (distance.py: "the minimum-variance/
// biased version"); it is 0 for identical sets. kUnbiased is eq. 3, leaving out the diagonals of Kxx and Kyy, as
// the CMMD paper's eq. 3 writes it.
enum class MmdEstimator { kBiased, kUnbiased };
struct MmdOptions {
  double sigma = kCmmdSigma;
  double scale = kCmmdScale;
  MmdEstimator estimator = MmdEstimator::kBiased;
  void Check() const;
};
// scale * MMD^2 between the rows of x and y with the Gaussian RBF kernel; the squared distances come from Gram
// matrices (Eigen products), as CMMD computes them. Throws when dimensions differ or a set is too small (1 row
// for kBiased, 2 for kUnbiased).
double Mmd(const Eigen::MatrixXd& x, const Eigen::MatrixXd& y, const MmdOptions& options = {});
// The same with every squared distance summed coordinate by coordinate (the reference of the tests).
double MmdReference(const Eigen::MatrixXd& x, const Eigen::MatrixXd& y, const MmdOptions& options = {});

}  // namespace satsplat::eval
