#include "photogrammetry/bias_adjustment.h"

#include <ceres/ceres.h>
#include <spdlog/spdlog.h>

#include <Eigen/Dense>
#include <cmath>
#include <limits>
#include <memory>
#include <nlohmann/json.hpp>

#include "util/atomic_file.h"
#include "util/error.h"
#include "util/options.h"
#include "util/quantile.h"

namespace satsplat::photogrammetry {
namespace {

using json = nlohmann::json;

// Gauss-Newton of IntersectTrack: at most this many iterations, stopping when the step is below the tolerance.
constexpr int kIntersectMaxIterations = 20;
constexpr double kIntersectToleranceM = 1e-6;
// The median of the norm of a 2D isotropic Gaussian of unit per-axis deviation: sqrt(2 ln 2) (Rayleigh).
constexpr double kMedianNormPerSigma = 1.1774100225154747;

// A point's prior towards its initial intersection, in pixels: weight (px / m) times the offset (m).
struct PointPrior {
  double weight;
  template <typename T>
  bool operator()(const T* dp, T* residual) const {
    for (int k = 0; k < 3; ++k) residual[k] = weight * dp[k];
    return true;
  }
};

// The full-image (A, t) of solver parameters.
void ToCorrection(const double* p, bool affine, const CorrectionFrame& f, ImageCorrection* c) {
  c->t = Eigen::Vector2d(p[0], p[1]);
  c->A.setIdentity();
  if (affine) {
    Eigen::Matrix2d D;
    D << p[2], p[3], p[4], p[5];
    c->A += D / f.scale;
    c->t -= D * f.centre / f.scale;
  }
}

json ToJson(const ImageCorrection& c) {
  return {{"name", c.name},
          {"A", {{c.A(0, 0), c.A(0, 1)}, {c.A(1, 0), c.A(1, 1)}}},
          {"t", {c.t.x(), c.t.y()}},
          {"adjusted", c.adjusted},
          {"gauge", c.gauge},
          {"observations", c.observations},
          {"rms_before_px", c.rms_before_px},
          {"rms_after_px", c.rms_after_px}};
}

}  // namespace

CorrectionFrame CorrectionFrameOf(int width, int height) {
  return {Eigen::Vector2d(0.5 * (width - 1), 0.5 * (height - 1)), std::max(1.0, 0.5 * std::max(width, height))};
}

PointFrame PointFrameAt(const Eigen::Vector3d& llh0) {
  PointFrame f;
  f.llh0 = llh0;
  f.m_per_deg_lon = kMetresPerDegree * std::cos(llh0.y() * M_PI / 180);
  f.m_per_deg_lat = kMetresPerDegree;
  return f;
}

const char* CorrectionModelName(CorrectionModel m) {
  return m == CorrectionModel::kAffine ? "affine" : "translation";
}
const char* RobustLossName(RobustLoss l) { return l == RobustLoss::kCauchy ? "cauchy" : "huber"; }

void BiasAdjustmentOptions::Check() const {
  SATSPLAT_CHECK_OPTION(std::isfinite(loss_scale_px) && loss_scale_px > 0, loss_scale_px,
                        "must be finite and > 0");
  SATSPLAT_CHECK_OPTION(std::isfinite(refine_loss_scale_px) && refine_loss_scale_px >= 0, refine_loss_scale_px,
                        "must be finite and >= 0 (0: no second robust solve)");
  SATSPLAT_CHECK_OPTION(std::isfinite(outlier_threshold_px) && outlier_threshold_px > 0, outlier_threshold_px,
                        "must be finite and > 0");
  SATSPLAT_CHECK_OPTION(std::isfinite(outlier_sigmas) && outlier_sigmas > 0, outlier_sigmas,
                        "must be finite and > 0");
  SATSPLAT_CHECK_OPTION(std::isfinite(point_prior_px_per_m) && point_prior_px_per_m > 0, point_prior_px_per_m,
                        "must be finite and > 0");
  SATSPLAT_CHECK_OPTION_GE(max_iterations, 1);
  SATSPLAT_CHECK_OPTION_GE(min_observations_per_image, 1);
}

const ImageCorrection* ImageCorrections::Find(const std::string& name) const {
  for (const ImageCorrection& c : images)
    if (c.name == name) return &c;
  return nullptr;
}

void ImageCorrections::Write(const std::filesystem::path& path) const {
  json j = {{"format", "satsplat-rpc-corrections"}, {"version", 1}, {"model", CorrectionModelName(model)}};
  j["images"] = json::array();
  for (const ImageCorrection& c : images) j["images"].push_back(ToJson(c));
  WriteTextAtomically(path, j.dump(2) + "\n");
}

ImageCorrections ImageCorrections::Read(const std::filesystem::path& path) {
  const std::string text = ReadTextFile(path);
  ImageCorrections out;
  try {
    const json j = json::parse(text);
    if (j.value("format", "") != "satsplat-rpc-corrections")
      FailFile(path.string(), "not an RPC corrections file (format '{}')", j.value("format", ""));
    if (j.value("version", 0) != 1)
      FailFile(path.string(), "RPC corrections version {} is not 1", j.value("version", 0));
    const std::string model = j.at("model").get<std::string>();
    if (model == "translation") {
      out.model = CorrectionModel::kTranslation;
    } else if (model == "affine") {
      out.model = CorrectionModel::kAffine;
    } else {
      FailFile(path.string(), "unknown correction model '{}' (expected translation or affine)", model);
    }
    for (const json& e : j.at("images")) {
      ImageCorrection c;
      c.name = e.at("name").get<std::string>();
      const json& a = e.at("A");
      c.A << a.at(0).at(0).get<double>(), a.at(0).at(1).get<double>(), a.at(1).at(0).get<double>(),
          a.at(1).at(1).get<double>();
      c.t = Eigen::Vector2d(e.at("t").at(0).get<double>(), e.at("t").at(1).get<double>());
      c.adjusted = e.at("adjusted").get<bool>();
      c.gauge = e.at("gauge").get<bool>();
      c.observations = e.at("observations").get<int>();
      c.rms_before_px = e.at("rms_before_px").get<double>();
      c.rms_after_px = e.at("rms_after_px").get<double>();
      if (!c.A.allFinite() || !c.t.allFinite()) FailFile(path.string(), "image {}: non-finite correction", c.name);
      if (out.model == CorrectionModel::kTranslation && !c.A.isIdentity())
        FailFile(path.string(), "image {}: a translation correction with A other than the identity", c.name);
      out.images.push_back(std::move(c));
    }
  } catch (const json::exception& e) {
    FailFile(path.string(), "bad RPC corrections JSON: {}", e.what());
  }
  return out;
}

Eigen::Vector2d CorrectedResidual(const geo::RpcModel& rpc, const ImageCorrection& c, const Eigen::Vector3d& llh,
                                  const Eigen::Vector2d& observed) {
  return c.Apply(ProjectRpc(rpc, llh.x(), llh.y(), llh.z())) - observed;
}

Eigen::Vector3d IntersectTrack(const std::vector<const geo::RpcModel*>& rpcs, const Track& track,
                               double start_height, const std::vector<ImageCorrection>* corrections,
                               double* rms_px) {
  SATSPLAT_CHECK(track.observations.size() >= 2, "a track needs 2 observations, got {}",
                 track.observations.size());
  const ImageCorrection identity;
  auto corr = [&](int i) -> const ImageCorrection& {
    return corrections ? (*corrections)[std::size_t(i)] : identity;
  };
  Eigen::Vector2d ll = Eigen::Vector2d::Zero();
  for (const Observation& o : track.observations) {
    const ImageCorrection& c = corr(o.image);
    ll += rpcs[std::size_t(o.image)]->Localize(c.A.inverse() * (o.pixel - c.t), start_height);
  }
  Eigen::Vector3d x(ll.x() / double(track.observations.size()), ll.y() / double(track.observations.size()),
                    start_height);
  const Eigen::Matrix<double, 3, 3> to_metres =
      Eigen::Vector3d(kMetresPerDegree * std::cos(x.y() * M_PI / 180), kMetresPerDegree, 1).asDiagonal();
  const Eigen::Index m = Eigen::Index(2 * track.observations.size());
  double rms = 0;
  for (int it = 0; it <= kIntersectMaxIterations; ++it) {
    Eigen::VectorXd r(m);
    Eigen::MatrixXd J(m, 3);
    for (std::size_t k = 0; k < track.observations.size(); ++k) {
      const Observation& o = track.observations[k];
      const geo::RpcModel& rpc = *rpcs[std::size_t(o.image)];
      const ImageCorrection& c = corr(o.image);
      r.segment<2>(Eigen::Index(2 * k)) = CorrectedResidual(rpc, c, x, o.pixel);
      // Jacobian with respect to metres east, north and up.
      J.middleRows<2>(Eigen::Index(2 * k)) = c.A * rpc.ProjectJacobian(x) * to_metres.inverse();
    }
    rms = std::sqrt(r.squaredNorm() / double(track.observations.size()));
    if (it == kIntersectMaxIterations) break;
    const Eigen::JacobiSVD<Eigen::MatrixXd> svd(J, Eigen::ComputeThinU | Eigen::ComputeThinV);
    const Eigen::Vector3d sv = svd.singularValues();
    if (!(sv(2) > 1e-9 * sv(0))) Fail("the track's lines of sight are parallel (singular intersection)");
    const Eigen::Vector3d step_m = -svd.solve(r);
    x += to_metres.inverse() * step_m;
    if (!x.allFinite()) Fail("the RPC intersection of a track diverged");
    if (step_m.norm() < kIntersectToleranceM) {
      // One more evaluation for the final residual.
      double s = 0;
      for (const Observation& o : track.observations)
        s += CorrectedResidual(*rpcs[std::size_t(o.image)], corr(o.image), x, o.pixel).squaredNorm();
      rms = std::sqrt(s / double(track.observations.size()));
      break;
    }
  }
  if (rms_px) *rms_px = rms;
  return x;
}

BiasAdjustmentReport AdjustBiases(const std::vector<io::SatImage>& images, const std::vector<Track>& tracks,
                                  const BiasAdjustmentOptions& options) {
  options.Check();
  if (images.size() < 2) Fail("bias adjustment needs at least 2 images, got {}", images.size());
  const bool affine = options.model == CorrectionModel::kAffine;
  const std::size_t n_images = images.size();
  std::vector<const geo::RpcModel*> rpcs;
  double start_h = 0;
  int with_alt = 0;
  for (const io::SatImage& im : images) {
    rpcs.push_back(&im.rpc);
    if (im.min_alt_m && im.max_alt_m) start_h += 0.5 * (*im.min_alt_m + *im.max_alt_m), ++with_alt;
  }
  start_h = with_alt ? start_h / with_alt : images[0].rpc.alt_offset;

  BiasAdjustmentReport rep;
  rep.tracks = int(tracks.size());
  rep.corrections.model = options.model;
  rep.corrections.images.resize(n_images);
  for (std::size_t i = 0; i < n_images; ++i) rep.corrections.images[i].name = images[i].name;

  // Initial points.
  std::vector<Eigen::Vector3d> llh0(tracks.size(), Eigen::Vector3d::Constant(std::nan("")));
  std::vector<char> alive(tracks.size(), 0);
  std::vector<int> obs_count(n_images, 0);
  Eigen::Vector3d mean_llh = Eigen::Vector3d::Zero();
  int n_alive = 0;
  for (std::size_t k = 0; k < tracks.size(); ++k) {
    for (const Observation& o : tracks[k].observations)
      SATSPLAT_CHECK(o.image >= 0 && std::size_t(o.image) < n_images, "track {} names image {} of {}", k, o.image,
                     n_images);
    try {
      llh0[k] = IntersectTrack(rpcs, tracks[k], start_h);
    } catch (const Error&) {
      continue;
    }
    alive[k] = 1;
    mean_llh += llh0[k];
    ++n_alive;
    for (const Observation& o : tracks[k].observations) ++obs_count[std::size_t(o.image)];
  }
  if (n_alive == 0) Fail("bias adjustment: none of the {} tracks could be intersected", tracks.size());
  mean_llh /= n_alive;

  // Adjustable images and the gauge.
  std::vector<char> adjustable(n_images, 0);
  int n_adjustable = 0;
  double best_zenith = std::numeric_limits<double>::max();
  for (std::size_t i = 0; i < n_images; ++i) {
    adjustable[i] = obs_count[i] >= options.min_observations_per_image;
    if (!adjustable[i]) {
      spdlog::warn("bias adjustment: image {} has {} observations (< {}): not adjusted", images[i].name,
                   obs_count[i], options.min_observations_per_image);
      continue;
    }
    ++n_adjustable;
    const double zenith = images[i].rpc.IncidenceAt(mean_llh).zenith_deg;
    if (zenith < best_zenith) best_zenith = zenith, rep.gauge_image = int(i);
  }
  if (n_adjustable < 2)
    Fail("bias adjustment: {} image(s) have at least {} tie point observations, need 2", n_adjustable,
         options.min_observations_per_image);

  std::vector<std::array<double, 6>> corr(n_images, std::array<double, 6>{0, 0, 0, 0, 0, 0});
  std::vector<Eigen::Vector3d> dp(tracks.size(), Eigen::Vector3d::Zero());
  std::vector<PointFrame> pframes(tracks.size());
  for (std::size_t k = 0; k < tracks.size(); ++k)
    if (alive[k]) pframes[k] = PointFrameAt(llh0[k]);
  std::vector<CorrectionFrame> cframes;
  for (const io::SatImage& im : images) cframes.push_back(CorrectionFrameOf(im.width, im.height));
  // used[k][j]: observation j of track k takes part.
  std::vector<std::vector<char>> used(tracks.size());
  for (std::size_t k = 0; k < tracks.size(); ++k) used[k].assign(tracks[k].observations.size(), alive[k]);

  auto residual_of = [&](std::size_t k, std::size_t j) {
    const Observation& o = tracks[k].observations[j];
    ImageCorrection c;
    ToCorrection(corr[std::size_t(o.image)].data(), affine, cframes[std::size_t(o.image)], &c);
    const PointFrame& f = pframes[k];
    const Eigen::Vector3d llh(f.llh0.x() + dp[k].x() / f.m_per_deg_lon, f.llh0.y() + dp[k].y() / f.m_per_deg_lat,
                              f.llh0.z() + dp[k].z());
    return CorrectedResidual(*rpcs[std::size_t(o.image)], c, llh, o.pixel);
  };

  // One solve: the first robust loss (options.loss), the second (Cauchy at refine_loss_scale_px), or squared.
  enum class Pass { kFirst, kCauchy, kFinal };
  auto make_loss = [&](Pass pass) -> ceres::LossFunction* {
    if (pass == Pass::kFinal) return nullptr;
    if (pass == Pass::kCauchy) return new ceres::CauchyLoss(options.refine_loss_scale_px);
    if (options.loss == RobustLoss::kCauchy) return new ceres::CauchyLoss(options.loss_scale_px);
    return new ceres::HuberLoss(options.loss_scale_px);
  };
  auto solve = [&](Pass pass) {
    ceres::Problem::Options po;
    ceres::Problem problem(po);
    for (std::size_t k = 0; k < tracks.size(); ++k) {
      int n_used = 0;
      for (char u : used[k]) n_used += u;
      if (n_used < 2) continue;
      for (std::size_t j = 0; j < tracks[k].observations.size(); ++j) {
        if (!used[k][j]) continue;
        const Observation& o = tracks[k].observations[j];
        ceres::LossFunction* loss = make_loss(pass);
        ceres::CostFunction* cost = nullptr;
        if (affine) {
          cost = new ceres::AutoDiffCostFunction<ReprojectionCost<6>, 2, 3, 6>(new ReprojectionCost<6>{
              rpcs[std::size_t(o.image)], pframes[k], cframes[std::size_t(o.image)], o.pixel});
        } else {
          cost = new ceres::AutoDiffCostFunction<ReprojectionCost<2>, 2, 3, 2>(new ReprojectionCost<2>{
              rpcs[std::size_t(o.image)], pframes[k], cframes[std::size_t(o.image)], o.pixel});
        }
        problem.AddResidualBlock(cost, loss, dp[k].data(), corr[std::size_t(o.image)].data());
      }
      problem.AddResidualBlock(
          new ceres::AutoDiffCostFunction<PointPrior, 3, 3>(new PointPrior{options.point_prior_px_per_m}), nullptr,
          dp[k].data());
    }
    for (std::size_t i = 0; i < n_images; ++i) {
      if (problem.HasParameterBlock(corr[i].data()) && (!adjustable[i] || int(i) == rep.gauge_image))
        problem.SetParameterBlockConstant(corr[i].data());
    }
    ceres::Solver::Options so;
    so.linear_solver_type = ceres::DENSE_SCHUR;
    so.max_num_iterations = options.max_iterations;
    so.num_threads = 1;  // one thread: the same result on every run
    so.logging_type = ceres::SILENT;
    ceres::Solver::Summary summary;
    ceres::Solve(so, &problem, &summary);
    spdlog::debug("bias adjustment: {}", summary.BriefReport());
    if (!summary.IsSolutionUsable()) Fail("bias adjustment: the solver failed: {}", summary.message);
  };

  solve(Pass::kFirst);
  if (options.refine_loss_scale_px > 0) solve(Pass::kCauchy);
  // Outlier rejection, then the final solve.
  std::vector<double> norms;
  for (std::size_t k = 0; k < tracks.size(); ++k)
    for (std::size_t j = 0; j < tracks[k].observations.size(); ++j)
      if (used[k][j]) norms.push_back(residual_of(k, j).norm());
  if (norms.empty()) Fail("bias adjustment: no observation to adjust");
  const double sigma = QuantileInPlace(norms, 0.5) / kMedianNormPerSigma;
  rep.outlier_threshold_px = std::min(options.outlier_threshold_px, options.outlier_sigmas * sigma);
  for (std::size_t k = 0; k < tracks.size(); ++k) {
    if (!alive[k]) continue;
    for (std::size_t j = 0; j < tracks[k].observations.size(); ++j) {
      if (used[k][j] && residual_of(k, j).norm() > rep.outlier_threshold_px) {
        used[k][j] = 0;
        ++rep.observations_rejected;
      }
    }
    int n_used = 0;
    for (char u : used[k]) n_used += u;
    if (n_used < 2) {
      rep.observations_rejected += n_used;
      std::fill(used[k].begin(), used[k].end(), 0);
    }
  }
  solve(Pass::kFinal);

  // Figures over the observations kept.
  std::vector<double> before2(n_images, 0), after2(n_images, 0);
  double sb = 0, sa = 0;
  rep.points_lon_lat_h.assign(tracks.size(), Eigen::Vector3d::Constant(std::nan("")));
  rep.used.resize(tracks.size());
  for (std::size_t k = 0; k < tracks.size(); ++k) {
    rep.used[k].assign(used[k].begin(), used[k].end());
    bool any = false;
    for (std::size_t j = 0; j < tracks[k].observations.size(); ++j) {
      if (!used[k][j]) continue;
      any = true;
      const Observation& o = tracks[k].observations[j];
      const double b2 =
          (ProjectRpc(*rpcs[std::size_t(o.image)], llh0[k].x(), llh0[k].y(), llh0[k].z()) - o.pixel).squaredNorm();
      const double a2 = residual_of(k, j).squaredNorm();
      before2[std::size_t(o.image)] += b2;
      after2[std::size_t(o.image)] += a2;
      sb += b2;
      sa += a2;
      ++rep.corrections.images[std::size_t(o.image)].observations;
      ++rep.observations;
    }
    if (any) {
      ++rep.tracks_used;
      const PointFrame& f = pframes[k];
      rep.points_lon_lat_h[k] = Eigen::Vector3d(f.llh0.x() + dp[k].x() / f.m_per_deg_lon,
                                                f.llh0.y() + dp[k].y() / f.m_per_deg_lat, f.llh0.z() + dp[k].z());
    }
  }
  if (rep.observations == 0) Fail("bias adjustment: every observation was rejected as an outlier");
  rep.rms_before_px = std::sqrt(sb / rep.observations);
  rep.rms_after_px = std::sqrt(sa / rep.observations);
  for (std::size_t i = 0; i < n_images; ++i) {
    ImageCorrection& c = rep.corrections.images[i];
    c.gauge = int(i) == rep.gauge_image;
    c.adjusted = adjustable[i] && c.observations > 0;
    if (c.adjusted) ToCorrection(corr[i].data(), affine, cframes[i], &c);
    if (c.observations > 0) {
      c.rms_before_px = std::sqrt(before2[i] / c.observations);
      c.rms_after_px = std::sqrt(after2[i] / c.observations);
    }
    spdlog::debug("bias adjustment: {}{}: t = ({:.3f}, {:.3f}) px, {} observations, RMS {:.3f} -> {:.3f} px",
                  c.name, c.gauge ? " (gauge)" : "", c.t.x(), c.t.y(), c.observations, c.rms_before_px,
                  c.rms_after_px);
  }
  spdlog::info(
      "bias adjustment ({}): {} of {} tracks, {} observations ({} rejected above {:.3f} px), RMS {:.3f} -> {:.3f} "
      "px, "
      "gauge {}",
      CorrectionModelName(options.model), rep.tracks_used, rep.tracks, rep.observations, rep.observations_rejected,
      rep.outlier_threshold_px, rep.rms_before_px, rep.rms_after_px, images[std::size_t(rep.gauge_image)].name);
  return rep;
}

splat::AffineCamera ApplyCorrection(const splat::AffineCamera& camera, const ImageCorrection& correction,
                                    const Eigen::Vector2d& window_origin) {
  splat::AffineCamera out = camera;
  out.W = correction.A * camera.W;
  out.b = correction.A * (camera.b + window_origin) + correction.t - window_origin;
  return out;
}

}  // namespace satsplat::photogrammetry
