#pragma once
// RPC bias adjustment, the second step of the stereo initialisation (paper, "Photogrammetric initialization":
// the camera parameters are refined by bundle adjustment before stereo). Each image gets an image-space
// correction of its RPC, corrected pixel = A_i rpc_i(X) + t_i (A_i = I for the default translation model), solved
// with Ceres together with one 3D point per tie-point track: a robust solve, the observations whose residual
// exceeds a threshold dropped, a final solve. The gauge: the most nadir image keeps A = I, t = 0, and each point
// has a weak prior towards its initial RPC intersection (as ASP's bundle_adjust --tri-weight), which pins the
// shift of the whole scene along the gauge image's line of sight that image-space translations cannot see.

#include <Eigen/Core>
#include <filesystem>
#include <string>
#include <vector>

#include "geo/rpc.h"
#include "io/dataset.h"
#include "photogrammetry/tie_points.h"
#include "splat/camera.h"

namespace satsplat::photogrammetry {

enum class CorrectionModel { kTranslation, kAffine };
const char* CorrectionModelName(CorrectionModel m);  // "translation", "affine"
enum class RobustLoss { kHuber, kCauchy };
const char* RobustLossName(RobustLoss l);  // "huber", "cauchy"

// Scale of the second robust solve's Cauchy loss, pixels (BiasAdjustmentOptions::refine_loss_scale_px).
inline constexpr double kBiasRefineCauchyScalePx = 0.3;

struct BiasAdjustmentOptions {
  CorrectionModel model = CorrectionModel::kTranslation;
  // Robust loss of the first solve and its scale (pixels): tie points are good to a fraction of a pixel, so
  // residuals beyond 1 px are down-weighted (ASP bundle_adjust's default robust threshold is 0.5 px, Cauchy).
  RobustLoss loss = RobustLoss::kHuber;
  double loss_scale_px = 1.0;
  // A second robust solve from the first's solution, Cauchy loss at this scale (pixels; 0 skips it), before the
  // outlier rejection. The first solve's Huber at 1 px copes with biases of many pixels; from its solution the
  // Cauchy at 0.3 px (two to three times the 0.10-0.15 px reprojection RMS of refined tie points; ASP
  // bundle_adjust's default is Cauchy at 0.5 px) takes the weight off the observations that are off by a few
  // tenths of a pixel in one direction, which a Huber at 1 px averages into the correction: an oblique image's
  // features at roof edges and facades, and shadow corners that move with the date's sun. On 14 `tiny` and
  // `small` seeds the worst image's recovery error drops on 12 (small seed 4: 0.373 -> 0.066 px) and is within
  // 0.1 px on 9 instead of 3; it rises on two, one of them an image with 12 observations (docs/benchmarks.md,
  // "RPC bias adjustment: recovery of injected biases").
  double refine_loss_scale_px = kBiasRefineCauchyScalePx;
  // After the robust solve, observations whose reprojection error exceeds the threshold k are dropped and tracks
  // left with fewer than 2 observations go; then a final solve with squared loss. k = min(outlier_threshold_px,
  // outlier_sigmas * sigma), sigma the robust per-axis spread of the residuals (their median norm / 1.1774, the
  // median of a 2D Gaussian's norm): the 3-sigma rule on a MAD-type estimate (Rousseeuw & Leroy 1987), capped at
  // 1 px, about three times the reprojection RMS of refined tie points (0.3 px on the synthetic scenes).
  double outlier_threshold_px = 1.0;
  double outlier_sigmas = 3.0;
  // Weight of each point's prior towards its initial RPC intersection, pixels per metre; fixes the gauge's
  // remaining freedom (ASP bundle_adjust --tri-weight, default 0.1). Small beside the ~2 px/m of every
  // observation at 0.5 m GSD, so it moves the solution by a negligible amount.
  double point_prior_px_per_m = 0.1;
  // Ceres iterations per solve.
  int max_iterations = 100;
  // An image with fewer observations is not adjusted (its correction stays the identity) and is flagged.
  int min_observations_per_image = 5;

  void Check() const;
};

// One image's correction: corrected pixel = A * rpc_pixel + t (full-image pixels, RPC convention).
struct ImageCorrection {
  std::string name;
  Eigen::Matrix2d A = Eigen::Matrix2d::Identity();
  Eigen::Vector2d t = Eigen::Vector2d::Zero();
  bool adjusted = false;  // false: too few observations, left at the identity
  bool gauge = false;     // the image held fixed
  int observations = 0;   // used in the final solve
  double rms_before_px = 0, rms_after_px = 0;

  Eigen::Vector2d Apply(const Eigen::Vector2d& rpc_pixel) const { return A * rpc_pixel + t; }
};

// The corrections of a set of images, stored with a job's outputs (docs/formats.md, "RPC corrections").
struct ImageCorrections {
  CorrectionModel model = CorrectionModel::kTranslation;
  std::vector<ImageCorrection> images;

  // The correction of the named image, or nullptr.
  const ImageCorrection* Find(const std::string& name) const;
  // JSON, format "satsplat-rpc-corrections", version 1; written atomically. Read throws FileError naming the
  // file and the problem.
  void Write(const std::filesystem::path& path) const;
  static ImageCorrections Read(const std::filesystem::path& path);
};

struct BiasAdjustmentReport {
  ImageCorrections corrections;  // per input image, in input order
  int gauge_image = -1;
  double rms_before_px = 0;  // over the observations kept, with the initial points and no correction
  double rms_after_px = 0;   // over the same observations after the final solve
  int tracks = 0, tracks_used = 0;
  int observations = 0, observations_rejected = 0;
  double outlier_threshold_px = 0;  // the threshold k used
  // Per track: the adjusted point (lon, lat, h), NaN for a track that was dropped.
  std::vector<Eigen::Vector3d> points_lon_lat_h;
  // Per track and observation: kept in the final solve (false for the rejected and for dropped tracks).
  std::vector<std::vector<bool>> used;
};

// The least-squares intersection of a track through the RPCs (Gauss-Newton on the reprojection error, started
// from the localisations at `start_height`), with `corrections` (indexed like `rpcs`) applied when given. Returns
// (lon, lat, h); `rms_px` receives the RMS reprojection error. Throws Error when it does not converge.
Eigen::Vector3d IntersectTrack(const std::vector<const geo::RpcModel*>& rpcs, const Track& track,
                               double start_height, const std::vector<ImageCorrection>* corrections = nullptr,
                               double* rms_px = nullptr);

// Projection of an RPC evaluated on any scalar type (Ceres jets): (col, row) of (lon, lat, h), as
// geo::RpcModel::Project.
template <typename T>
Eigen::Matrix<T, 2, 1> ProjectRpc(const geo::RpcModel& rpc, const T& lon, const T& lat, const T& h) {
  const T l = (lon - rpc.lon_offset) / rpc.lon_scale;
  const T p = (lat - rpc.lat_offset) / rpc.lat_scale;
  const T z = (h - rpc.alt_offset) / rpc.alt_scale;
  // RPC00B term order (geo/rpc.h).
  const T t[20] = {T(1),      l,         p,         z,         l * p,     l * z,     p * z,
                   l * l,     p * p,     z * z,     p * l * z, l * l * l, l * p * p, l * z * z,
                   l * l * p, p * p * p, p * z * z, l * l * z, p * p * z, z * z * z};
  auto poly = [&](const geo::RpcPolynomial& c) {
    T s = T(0);
    for (int i = 0; i < 20; ++i) s += c[std::size_t(i)] * t[i];
    return s;
  };
  return {poly(rpc.col_num) / poly(rpc.col_den) * rpc.col_scale + rpc.col_offset,
          poly(rpc.row_num) / poly(rpc.row_den) * rpc.row_scale + rpc.row_offset};
}

// Metres per degree of latitude (WGS84 mean, to 0.5 %): only scales the points' parameters to metres for the
// solver's conditioning and for the prior's units; the projection itself stays exact.
inline constexpr double kMetresPerDegree = 111320.0;

// Parameters of one image's correction in the solver: the translation t (pixels), and for the affine model D
// (row-major 2 x 2) acting on the pixel's offset from the image centre in units of `scale` (half the larger
// image side), so that all parameters are pixels: corrected = P + t + D (P - centre) / scale.
struct CorrectionFrame {
  Eigen::Vector2d centre = Eigen::Vector2d::Zero();
  double scale = 1;
};
CorrectionFrame CorrectionFrameOf(int width, int height);

// A point's parameters in the solver: metres east, north and up from its initial intersection llh0:
// (lon, lat, h) = llh0 + (dx / m_per_deg_lon, dy / m_per_deg_lat, dz).
struct PointFrame {
  Eigen::Vector3d llh0 = Eigen::Vector3d::Zero();
  double m_per_deg_lon = kMetresPerDegree, m_per_deg_lat = kMetresPerDegree;
};
PointFrame PointFrameAt(const Eigen::Vector3d& llh0);

// The reprojection residual of one observation, the solver's cost (Ceres autodiff): point parameters dp (3),
// correction parameters corr (kCorrectionParams = 2: t; 6: t then D row-major), residual (2) =
// P + t [+ D (P - centre) / scale] - observed with P the RPC projection of the point.
template <int kCorrectionParams>
struct ReprojectionCost {
  static_assert(kCorrectionParams == 2 || kCorrectionParams == 6);
  const geo::RpcModel* rpc = nullptr;
  PointFrame point;
  CorrectionFrame frame;
  Eigen::Vector2d observed = Eigen::Vector2d::Zero();

  template <typename T>
  bool operator()(const T* dp, const T* corr, T* residual) const {
    const T lon = T(point.llh0.x()) + dp[0] / point.m_per_deg_lon;
    const T lat = T(point.llh0.y()) + dp[1] / point.m_per_deg_lat;
    const T h = T(point.llh0.z()) + dp[2];
    const Eigen::Matrix<T, 2, 1> px = ProjectRpc(*rpc, lon, lat, h);
    T c = px(0) + corr[0], r = px(1) + corr[1];
    if constexpr (kCorrectionParams == 6) {
      const T u = (px(0) - frame.centre.x()) / frame.scale, v = (px(1) - frame.centre.y()) / frame.scale;
      c += corr[2] * u + corr[3] * v;
      r += corr[4] * u + corr[5] * v;
    }
    residual[0] = c - observed.x();
    residual[1] = r - observed.y();
    return true;
  }
};

// The residual of one observation as the solver sees it: A * rpc(X) + t - observed, with X = (lon, lat, h).
Eigen::Vector2d CorrectedResidual(const geo::RpcModel& rpc, const ImageCorrection& c, const Eigen::Vector3d& llh,
                                  const Eigen::Vector2d& observed);

// Adjusts the RPCs of `images` with `tracks` (observations index `images`). The gauge is the image of the
// smallest view zenith angle at the tracks' mean point. Throws Error when fewer than 2 images are adjustable or
// no track is left.
BiasAdjustmentReport AdjustBiases(const std::vector<io::SatImage>& images, const std::vector<Track>& tracks,
                                  const BiasAdjustmentOptions& options);

// The affine camera of an RPC (fitted in full-image pixels, or in a window whose top-left pixel is
// `window_origin` of the full image) with the correction composed onto it: pixel' = A (W p + b + o) + t - o.
splat::AffineCamera ApplyCorrection(const splat::AffineCamera& camera, const ImageCorrection& correction,
                                    const Eigen::Vector2d& window_origin = Eigen::Vector2d::Zero());

}  // namespace satsplat::photogrammetry
