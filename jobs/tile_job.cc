#include "jobs/tile_job.h"

#include <spdlog/spdlog.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <nlohmann/json.hpp>

#include "eval/dsm_eval.h"
#include "geo/affine.h"
#include "geo/sun.h"
#include "io/model_store.h"
#include "io/quicklook.h"
#include "io/raster.h"
#include "optim/model.h"
#include "photogrammetry/dsm_to_surfels.h"
#include "splat/rasterizer.h"
#include "util/atomic_file.h"
#include "util/error.h"
#include "util/timer.h"

namespace satsplat::jobs {
namespace fs = std::filesystem;
using nlohmann::json;

namespace {

// Margin of altitude around the init DSM's range for the affine fits (metres).
constexpr double kAltitudeMarginM = 5.0;
// Pixels around the tile's projection kept when cropping an image to the tile.
constexpr int kCropMarginPx = 8;
// Nodata of exported DSMs (as DFC2019 and the synth truth).
constexpr float kDsmNodata = -9999.0f;
// Pixels whose mid-altitude ground point lies within this distance of the tile's edge are left out of the
// losses (the surfels there lack the neighbours outside the tile).
constexpr double kMaskInsetM = 1.0;
// Surfels whose normal is within acos(0.25) = 75.5 deg of horizontal are facades for the DSM export.
constexpr float kDsmMinNormalZ = 0.25f;
// Percentile of the initial DSM's heights taken as the ground level, the frame's height origin.
constexpr double kGroundPercentile = 0.1;
// A tile's extent may pass the init DSM's edge by this fraction of a cell (rounding of UTM coordinates).
constexpr double kTileEdgeSlackCells = 1e-3;
// Minimum number of images for a tile.
constexpr int kMinImages = 2;

io::StoredModel ToStored(const JobContext& ctx, const optim::SceneModel& m) {
  io::StoredModel s;
  s.utm_epsg = ctx.frame->zone().Epsg();
  s.origin_utm_h = ctx.frame->origin();
  s.surfels = m.surfels;
  for (const auto& v : ctx.views) s.image_names.push_back(v.name);
  s.radiometry = m.radiometry;
  s.camera_offsets_px = m.camera_offsets_px;
  s.attributes["config"] = ctx.options.config.ToToml();
  return s;
}

optim::SceneModel FromStored(const io::StoredModel& s) {
  optim::SceneModel m;
  m.surfels = s.surfels;
  m.radiometry = s.radiometry;
  m.camera_offsets_px = s.camera_offsets_px;
  return m;
}

// Reads an image as 3 x H x W floats in [0, 1]: 8-bit over 255, 16-bit over the 99.9th percentile (pan-sharpened
// or raw DNs have no fixed white), single bands repeated.
splat::Image<float> ReadTarget(const io::SatImage& im, int c0, int r0, int w, int h) {
  io::RasterFile f(im.image_path);
  const io::Image all = f.Read();
  splat::Image<float> t(3, h, w);
  double white = 255.0;
  if (f.bits_per_sample() > 8) {
    std::vector<float> v(all.data);
    std::nth_element(v.begin(), v.begin() + std::ptrdiff_t(v.size() * 999 / 1000), v.end());
    white = std::max(1.0f, v[v.size() * 999 / 1000]);
  }
  for (int c = 0; c < 3; ++c) {
    const int band = std::min(c, all.bands - 1);
    for (int r = 0; r < h; ++r)
      for (int col = 0; col < w; ++col) {
        const int rr = std::clamp(r0 + r, 0, all.height - 1), cc = std::clamp(c0 + col, 0, all.width - 1);
        t.at(c, r, col) = float(std::clamp(all.at(band, rr, cc) / white, 0.0, 1.0));
      }
  }
  return t;
}

// The window of an image's monocular depth map that the view keeps; FileError for non-finite values.
splat::Image<float> ReadMonoDepth(const io::SatImage& im, int c0, int r0, int w, int h) {
  io::RasterFile f(im.depth_path);
  const io::Image d = f.ReadWindow(c0, r0, w, h, {1});
  const auto nodata = f.nodata();
  splat::Image<float> t(1, h, w);
  for (int r = 0; r < h; ++r)
    for (int c = 0; c < w; ++c) {
      const float v = d.at(0, r, c);
      if (!std::isfinite(v) || (nodata && double(v) == *nodata)) {
        FailFile(im.depth_path.string(), "has no depth at pixel ({}, {}); fill it before the run", c0 + c, r0 + r);
      }
      t.at(0, r, c) = v;
    }
  return t;
}

// Sets up the frame, the tile box from the init DSM and the training views.
void Prepare(JobContext& ctx) {
  const JobConfig& cfg = ctx.options.config;
  ctx.dataset = io::ReadDataset(ctx.options.dataset);
  if (int(ctx.dataset.images.size()) < kMinImages) {
    FailFile(ctx.options.dataset.string(), "holds {} image(s); a tile needs at least {}",
             ctx.dataset.images.size(), kMinImages);
  }
  for (const auto& im : ctx.dataset.images) {
    if (im.image_path.empty()) FailFile(im.metadata_path.string(), "has no image file beside it");
  }
  if (cfg.initialise.dsm.empty()) {
    Fail(
        "no initial DSM: pass --init-dsm DSM.tif or --set initialise.dsm=PATH (stereo initialisation is planned)");
  }
  const fs::path dsm_path = cfg.initialise.dsm;
  io::RasterFile dsm_file(dsm_path);
  const auto georef = dsm_file.georeference();
  if (!georef) FailFile(dsm_path.string(), "has no georeferencing");
  const int epsg = georef->epsg;
  if (!((epsg > 32600 && epsg <= 32660) || (epsg > 32700 && epsg <= 32760))) {
    FailFile(dsm_path.string(), "is in EPSG:{}; the initial DSM must be in a UTM zone (EPSG 326zz or 327zz)",
             epsg);
  }
  const geo::UtmZone zone{epsg % 100, epsg < 32700};
  const auto& gt = georef->geotransform;
  double e0 = gt[0], n0 = gt[3], e1 = gt[0] + gt[1] * dsm_file.width(), n1 = gt[3] + gt[5] * dsm_file.height();
  int win_c0 = 0, win_r0 = 0, win_w = dsm_file.width(), win_h = dsm_file.height();
  if (const auto& t = ctx.options.tile_utm) {
    // The tile's extent inside the DSM's: its window of cells.
    const double slack = kTileEdgeSlackCells * std::abs(gt[1]);
    if ((*t)[0] < std::min(e0, e1) - slack || (*t)[2] > std::max(e0, e1) + slack ||
        (*t)[1] < std::min(n0, n1) - slack || (*t)[3] > std::max(n0, n1) + slack) {
      FailFile(dsm_path.string(), "does not cover the tile E {:.2f}..{:.2f}, N {:.2f}..{:.2f}", (*t)[0], (*t)[2],
               (*t)[1], (*t)[3]);
    }
    win_c0 = std::clamp(int(std::floor(((*t)[0] - gt[0]) / gt[1] + 1e-6)), 0, dsm_file.width() - 1);
    win_r0 = std::clamp(int(std::floor(((*t)[3] - gt[3]) / gt[5] + 1e-6)), 0, dsm_file.height() - 1);
    win_w = std::clamp(int(std::ceil(((*t)[2] - gt[0]) / gt[1] - 1e-6)), win_c0 + 1, dsm_file.width()) - win_c0;
    win_h = std::clamp(int(std::ceil(((*t)[1] - gt[3]) / gt[5] - 1e-6)), win_r0 + 1, dsm_file.height()) - win_r0;
    e0 = (*t)[0], e1 = (*t)[2], n0 = (*t)[3], n1 = (*t)[1];
  }
  const io::Image dsm = dsm_file.ReadWindow(win_c0, win_r0, win_w, win_h, {1});
  const auto nodata = dsm_file.nodata();
  std::vector<float> valid;
  for (float v : dsm.data) {
    if (std::isfinite(v) && !(nodata && v == float(*nodata))) valid.push_back(v);
  }
  if (valid.empty()) FailFile(dsm_path.string(), "holds no valid heights");
  std::sort(valid.begin(), valid.end());
  const double lo = valid.front(), hi = valid.back();
  // The frame's height origin at ground level: the rasterizer's altitude maps are blended values (sum w_i z_i),
  // so where coverage is partial they shrink towards z = 0; with z measured from the ground that error is a
  // fraction of a building's height rather than of the ellipsoidal height (-25 m at Jacksonville).
  const double h0 = std::round(valid[std::size_t(kGroundPercentile * double(valid.size() - 1))]);
  const Eigen::Vector3d origin(std::round(0.5 * (e0 + e1)), std::round(0.5 * (n0 + n1)), h0);
  ctx.frame.emplace(zone, origin);
  ctx.x0 = std::min(e0, e1) - origin.x(), ctx.x1 = std::max(e0, e1) - origin.x();
  ctx.y0 = std::min(n0, n1) - origin.y(), ctx.y1 = std::max(n0, n1) - origin.y();
  ctx.z_min = lo - h0 - kAltitudeMarginM, ctx.z_max = hi - h0 + kAltitudeMarginM;

  const Eigen::Vector3d centre_llh =
      ctx.frame->LonLatHFromTile({0.5 * (ctx.x0 + ctx.x1), 0.5 * (ctx.y0 + ctx.y1), 0});
  const double convergence = ctx.frame->MeridianConvergenceDeg(centre_llh.x(), centre_llh.y());
  geo::Box3 box{{ctx.x0, ctx.y0, ctx.z_min}, {ctx.x1, ctx.y1, ctx.z_max}};
  int covering = 0;
  double gsd_sum = 0;
  for (const auto& im : ctx.dataset.images) {
    const auto& only = ctx.options.images;
    if (!only.empty() && std::find(only.begin(), only.end(), im.name) == only.end()) continue;
    const geo::AffineFit fit = geo::FitAffineCamera(im.rpc, *ctx.frame, box, im.width, im.height);
    // Crop the image to the tile's projection.
    Eigen::Vector2d pmin = Eigen::Vector2d::Constant(1e30), pmax = Eigen::Vector2d::Constant(-1e30);
    for (int k = 0; k < 8; ++k) {
      const Eigen::Vector3d p((k & 1) ? box.max.x() : box.min.x(), (k & 2) ? box.max.y() : box.min.y(),
                              (k & 4) ? box.max.z() : box.min.z());
      const Eigen::Vector2d x = fit.camera.Project(p);
      pmin = pmin.cwiseMin(x), pmax = pmax.cwiseMax(x);
    }
    const int c0 = std::max(0, int(std::floor(pmin.x())) - kCropMarginPx);
    const int r0 = std::max(0, int(std::floor(pmin.y())) - kCropMarginPx);
    const int c1 = std::min(im.width, int(std::ceil(pmax.x())) + kCropMarginPx + 1);
    const int r1 = std::min(im.height, int(std::ceil(pmax.y())) + kCropMarginPx + 1);
    const Eigen::Vector2d centre_px = fit.camera.Project(box.min + 0.5 * (box.max - box.min));
    const bool sees_centre =
        centre_px.x() >= 0 && centre_px.y() >= 0 && centre_px.x() < im.width && centre_px.y() < im.height;
    if (!sees_centre || c1 - c0 < 16 || r1 - r0 < 16) {
      spdlog::warn("{}: does not see the tile; left out", im.name);
      continue;
    }
    ++covering;
    optim::TrainingView v;
    v.name = im.name;
    v.camera = fit.camera;
    v.camera.b -= Eigen::Vector2d(c0, r0);
    v.camera.width = c1 - c0;
    v.camera.height = r1 - r0;
    double az, el;
    if (im.sun_azimuth_deg && im.sun_elevation_deg) {
      az = *im.sun_azimuth_deg, el = *im.sun_elevation_deg;
    } else if (im.acquisition_time) {
      const auto s = geo::ComputeSolarPosition(*im.acquisition_time, centre_llh.x(), centre_llh.y());
      az = s.azimuth_deg, el = s.elevation_deg;
    } else {
      FailFile(im.metadata_path.string(), "has neither sun angles nor an acquisition time; shadows need the sun");
    }
    v.sun_dir_in_tile = geo::SunDirection(az - convergence, el);
    v.target = ReadTarget(im, c0, r0, v.camera.width, v.camera.height);
    if (cfg.optimise.depth_prior && !im.depth_path.empty()) {
      v.mono_depth = ReadMonoDepth(im, c0, r0, v.camera.width, v.camera.height);
    }
    // Pixels whose line of sight at mid altitude falls inside the tile: the surfels cover only the tile.
    Eigen::Matrix3d M;
    M << v.camera.W, Eigen::RowVector3d(0, 0, 1);
    const Eigen::Matrix3d K = M.inverse();
    const double z_mid = 0.5 * (ctx.z_min + ctx.z_max);
    v.mask = splat::Image<float>(1, v.camera.height, v.camera.width);
    for (int r = 0; r < v.camera.height; ++r)
      for (int c = 0; c < v.camera.width; ++c) {
        const Eigen::Vector3d p = K * Eigen::Vector3d(c - v.camera.b.x(), r - v.camera.b.y(), z_mid);
        v.mask.at(0, r, c) = p.x() > ctx.x0 + kMaskInsetM && p.x() < ctx.x1 - kMaskInsetM &&
                                     p.y() > ctx.y0 + kMaskInsetM && p.y() < ctx.y1 - kMaskInsetM
                                 ? 1.0f
                                 : 0.0f;
      }
    gsd_sum += 1.0 / std::sqrt(std::abs(fit.camera.W.leftCols<2>().determinant()));
    ctx.views.push_back(std::move(v));
  }
  if (covering < kMinImages) {
    FailFile(dsm_path.string(), "does not cover the area the images see ({} of {} images see its centre)",
             covering, ctx.dataset.images.size());
  }
  ctx.source_gsd_m = gsd_sum / covering;
}

class InitialiseStage : public Stage {
 public:
  std::string name() const override { return "initialise"; }
  bool Complete(const JobContext& ctx) const override { return fs::exists(ctx.Out("initialise/model.h5")); }
  void Run(JobContext& ctx) override {
    const JobConfig& cfg = ctx.options.config;
    std::optional<Eigen::AlignedBox2d> box;
    if (ctx.options.tile_utm)
      box = Eigen::AlignedBox2d(Eigen::Vector2d(ctx.x0, ctx.y0), Eigen::Vector2d(ctx.x1, ctx.y1));
    photogrammetry::DsmGrid grid = photogrammetry::ReadDsmInTileFrame(cfg.initialise.dsm, *ctx.frame, box);
    if (cfg.initialise.fill_holes) {
      const int filled = photogrammetry::FillDsmHoles(&grid);
      spdlog::info("initialise: filled {} of {} DSM cells ({:.1f} %) from the holes' rims", filled,
                   grid.dsm.width * grid.dsm.height, 100.0 * filled / double(grid.dsm.width * grid.dsm.height));
    }
    photogrammetry::DsmToSurfelsOptions o;
    o.seed = cfg.job.seed;
    o.samples_per_flat_cell = cfg.initialise.samples_per_flat_cell;
    o.max_samples_per_cell = cfg.initialise.max_samples_per_cell;
    o.scale_per_spacing = cfg.initialise.scale_per_spacing;
    optim::SceneModel m;
    m.surfels = photogrammetry::DsmToSurfels(grid, o);
    SATSPLAT_CHECK(m.surfels.size() > 0, "the initial DSM gave no surfels");
    if (cfg.initialise.ground_candidates) {
      photogrammetry::GroundCandidateOptions go;
      go.window_m = cfg.initialise.ground_window_m;
      go.opacity = cfg.initialise.ground_candidate_opacity;
      go.min_slope_deg = cfg.initialise.ground_candidate_min_slope_deg;
      go.scale_per_spacing = cfg.initialise.scale_per_spacing;
      const auto candidates = photogrammetry::GroundCandidates(grid, go);
      // The DSM's surfels over the candidates start fainter than them (initialise.ground_upper_opacity), so that
      // the images can reveal the ground where they see it and restore the DSM's surface where they see that.
      const float upper =
          float(std::log(cfg.initialise.ground_upper_opacity / (1 - cfg.initialise.ground_upper_opacity)));
      int lowered = 0;
      for (int i = 0; i < m.surfels.size(); ++i) {
        const long cell =
            photogrammetry::CellIndexAt(grid, m.surfels.means_in_tile(i, 0), m.surfels.means_in_tile(i, 1));
        if (cell >= 0 && candidates.cells[std::size_t(cell)]) m.surfels.opacity_logits(i) = upper, ++lowered;
      }
      spdlog::info("initialise: {} ground candidates under steep raised DSM cells ({} DSM surfels above them)",
                   candidates.surfels.size(), lowered);
      optim::AppendSurfels(candidates.surfels, &m.surfels);
    }
    // Albedo from the images: the median of each surfel centre's colour over the views that see it inside.
    const int n = m.surfels.size();
#pragma omp parallel for schedule(static)
    for (int i = 0; i < n; ++i) {
      const Eigen::Vector3d p = m.surfels.means_in_tile.row(i).cast<double>().transpose();
      std::vector<float> samples[3];
      for (const auto& v : ctx.views) {
        const Eigen::Vector2d x = v.camera.W * p + v.camera.b;
        const int c = int(std::lround(x.x())), r = int(std::lround(x.y()));
        if (c < 0 || r < 0 || c >= v.camera.width || r >= v.camera.height) continue;
        for (int ch = 0; ch < 3; ++ch) samples[ch].push_back(v.target.at(ch, r, c));
      }
      for (int ch = 0; ch < 3 && !samples[ch].empty(); ++ch) {
        auto mid = samples[ch].begin() + std::ptrdiff_t(samples[ch].size() / 2);
        std::nth_element(samples[ch].begin(), mid, samples[ch].end());
        m.surfels.features(i, ch) = *mid;
      }
    }
    m.radiometry.resize(ctx.views.size());
    m.camera_offsets_px.assign(ctx.views.size(), Eigen::Vector2d::Zero());
    fs::create_directories(ctx.Out("initialise"));
    io::WriteModelHdf5(ctx.Out("initialise/model.h5"), ToStored(ctx, m));
    spdlog::info("initialise: {} surfels from {}", n, cfg.initialise.dsm);
  }
};

double MeanPsnr(const optim::Trainer& t) {
  double s = 0;
  for (int i = 0; i < int(t.views().size()); ++i) {
    const auto& v = t.views()[std::size_t(i)];
    s += optim::Psnr(t.RenderView(i), v.target, v.mask.empty() ? nullptr : &v.mask);
  }
  return s / double(t.views().size());
}

class OptimiseStage : public Stage {
 public:
  explicit OptimiseStage(TileJobResult* result) : result_(result) {}
  std::string name() const override { return "optimise"; }
  bool Complete(const JobContext& ctx) const override { return fs::exists(ctx.Out("optimise/model.h5")); }
  void Run(JobContext& ctx) override {
    const JobConfig& cfg = ctx.options.config;
    optim::SceneModel init = FromStored(io::ReadModelHdf5(ctx.Out("initialise/model.h5")));
    const double half = 0.5 * std::max(ctx.x1 - ctx.x0, ctx.y1 - ctx.y0);
    optim::OptimiseOptions oo = cfg.optimise;
    oo.seed = cfg.job.seed;
    optim::Trainer trainer(ctx.views, init, oo, half, ctx.source_gsd_m);
    if (oo.distortion_ndc)
      spdlog::info("optimise: distortion on NDC depth, one unit {:.2f} m", trainer.depth_unit_m());
    const fs::path ckpt = ctx.Out("optimise/checkpoint.h5");
    fs::create_directories(ctx.Out("optimise"));
    json info;
    if (fs::exists(ckpt)) {
      trainer.LoadState(ReadCheckpoint(ckpt));
      spdlog::info("optimise: resuming at iteration {} from {}", trainer.iteration(), ckpt.string());
    } else {
      const double psnr = MeanPsnr(trainer);
      WriteTextAtomically(ctx.Out("optimise/start.json"), json{{"psnr_before_db", psnr}}.dump(2) + "\n");
    }
    Timer timer;
    int run = 0;
    optim::StepStats last;
    while (trainer.iteration() < oo.iterations) {
      if (ctx.options.stop_after_iterations >= 0 && run >= ctx.options.stop_after_iterations) {
        WriteCheckpoint(ckpt, trainer.SaveState());
        result_->complete = false;
        stopped_ = true;
        return;
      }
      last = trainer.Step();
      ++run;
      if (ctx.options.on_step) ctx.options.on_step(last, oo.iterations);
      if (trainer.iteration() % cfg.job.checkpoint_every == 0 && trainer.iteration() < oo.iterations) {
        WriteCheckpoint(ckpt, trainer.SaveState());
      }
    }
    const double psnr_after = MeanPsnr(trainer);
    io::StoredModel stored = ToStored(ctx, trainer.model());
    stored.attributes["iteration"] = std::to_string(trainer.iteration());
    io::WriteModelHdf5(ctx.Out("optimise/model.h5"), stored);
    json start = json::parse(ReadTextFile(ctx.Out("optimise/start.json")));
    start["psnr_after_db"] = psnr_after;
    start["iterations"] = trainer.iteration();
    start["seconds_last_run"] = timer.Seconds();
    start["surfels"] = trainer.model().surfels.size();
    start["last_losses"] = {{"total", last.loss_total}, {"img", last.loss_img},      {"shadow", last.loss_shadow},
                            {"norm", last.loss_norm},   {"dist", last.loss_dist},    {"ent", last.loss_ent},
                            {"depth", last.loss_depth}, {"refine", last.loss_refine}};
    WriteTextAtomically(ctx.Out("optimise/summary.json"), start.dump(2) + "\n");
  }
  bool stopped() const { return stopped_; }

 private:
  TileJobResult* result_;
  bool stopped_ = false;
};

// The model's DSM: a nadir orthographic camera on the DSM grid, median altitude where the surface is opaque.
void WriteModelDsm(const JobContext& ctx, const optim::SceneModel& model, const fs::path& path) {
  const JobConfig& cfg = ctx.options.config;
  const double g = cfg.exports.dsm_gsd_m;
  const int w = int(std::lround((ctx.x1 - ctx.x0) / g)), h = int(std::lround((ctx.y1 - ctx.y0) / g));
  splat::AffineCamera nadir;
  nadir.W << 1.0 / g, 0, 0, 0, -1.0 / g, 0;
  nadir.b = Eigen::Vector2d(-(ctx.x0 + 0.5 * g) / g, (ctx.y1 - 0.5 * g) / g);
  nadir.width = w, nadir.height = h;
  splat::RenderOptions ro;
  ro.features = false;
  ro.alpha = ro.median = true;
  ro.depth_measure = splat::DepthMeasure::kAltitude;
  // Facade surfels are edge-on to a nadir camera: only the low-pass filter draws them, at their centre's
  // altitude, which would raise the ground beside every wall. The surface seen from above is made of the
  // others.
  std::vector<int> upward;
  for (int i = 0; i < model.surfels.size(); ++i) {
    const Eigen::Vector4f q = model.surfels.quats.row(i).transpose();
    const Eigen::Matrix3f R = Eigen::Quaternionf(q[0], q[1], q[2], q[3]).normalized().toRotationMatrix();
    if (std::abs(R(2, 2)) >= kDsmMinNormalZ) upward.push_back(i);
  }
  const auto out = splat::Render<float>(optim::SelectSurfels(model.surfels, upward), nadir, ro);
  io::Image dsm(w, h, 1, kDsmNodata);
  for (int r = 0; r < h; ++r)
    for (int c = 0; c < w; ++c) {
      if (out.alpha.at(0, r, c) > 0.5f) dsm.at(0, r, c) = out.median.at(0, r, c) + float(ctx.frame->origin().z());
    }
  io::GeoTiffOptions go;
  go.nodata = kDsmNodata;
  go.georeference =
      io::GeoReference{{ctx.frame->origin().x() + ctx.x0, g, 0, ctx.frame->origin().y() + ctx.y1, 0, -g},
                       ctx.frame->zone().Epsg(),
                       ""};
  io::WriteGeoTiff(path, dsm, go);
}

class ExportStage : public Stage {
 public:
  std::string name() const override { return "export"; }
  bool Complete(const JobContext& ctx) const override { return fs::exists(ctx.Out("metrics.json")); }
  void Run(JobContext& ctx) override {
    const JobConfig& cfg = ctx.options.config;
    const io::StoredModel stored = io::ReadModelHdf5(ctx.Out("optimise/model.h5"));
    const optim::SceneModel model = FromStored(stored);
    WriteModelDsm(ctx, model, ctx.Out("dsm.tif"));
    WriteModelDsm(ctx, FromStored(io::ReadModelHdf5(ctx.Out("initialise/model.h5"))),
                  ctx.Out("initialise/dsm.tif"));
    io::WriteModelHdf5(ctx.Out("model.h5"), stored);
    if (cfg.exports.ply) io::WriteModelPly(ctx.Out("model.ply"), stored);
    if (cfg.exports.renders) {
      fs::create_directories(ctx.Out("renders"));
      const double half = 0.5 * std::max(ctx.x1 - ctx.x0, ctx.y1 - ctx.y0);
      optim::OptimiseOptions oo = cfg.optimise;
      optim::Trainer view_renderer(ctx.views, model, oo, half, ctx.source_gsd_m);
      for (int i = 0; i < int(ctx.views.size()); ++i) {
        const splat::Image<float> img = view_renderer.RenderView(i);
        io::RgbImage png(img.width, img.height);
        for (int r = 0; r < img.height; ++r)
          for (int c = 0; c < img.width; ++c)
            for (int ch = 0; ch < 3; ++ch) {
              png.rgb[(std::size_t(r) * img.width + c) * 3 + ch] =
                  std::uint8_t(std::lround(255.0 * std::clamp(double(img.at(ch, r, c)), 0.0, 1.0)));
            }
        io::WritePng(ctx.Out("renders/" + ctx.views[std::size_t(i)].name + ".png"), png);
      }
    }
    json metrics = json::parse(ReadTextFile(ctx.Out("optimise/summary.json")));
    metrics["format"] = "satsplat-metrics";
    metrics["version"] = 1;
    metrics["dsm"] = ctx.Out("dsm.tif").string();
    metrics["model_h5"] = ctx.Out("model.h5").string();
    metrics["images"] = ctx.views.size();
    {
      int with_depth = 0;
      for (const auto& v : ctx.views) with_depth += v.mono_depth.empty() ? 0 : 1;
      const auto& o = ctx.options.config.optimise;
      metrics["depth_prior"] = !o.depth_prior ? std::string("switched off (optimise.depth_prior = false)")
                               : with_depth == 0
                                   ? std::string("no depth maps given: inactive")
                                   : fmt::format("{} of {} views with depth maps, first {} iterations", with_depth,
                                                 ctx.views.size(), o.depth_prior_iterations);
    }
    if (ctx.dataset.truth_dsm) {
      eval::DsmEvalInputs in;
      in.gt = *ctx.dataset.truth_dsm;
      in.gt_txt = ctx.dataset.truth_dsm_txt;
      in.cls = ctx.dataset.truth_cls;
      in.pred = ctx.Out("dsm.tif");
      const auto after = eval::EvaluateDsmFiles(in, {});
      in.pred = cfg.initialise.dsm;
      const auto before = eval::EvaluateDsmFiles(in, {});
      in.pred = ctx.Out("initialise/dsm.tif");
      const auto initial_model = eval::EvaluateDsmFiles(in, {});
      metrics["dsm_eval"] = {{"exported", eval::ToJson(after)},
                             {"initial_dsm", eval::ToJson(before)},
                             {"initial_model", eval::ToJson(initial_model)}};
      metrics["mae_reg_m"] = after.evaluation.scene.mae_reg_m;
      metrics["init_mae_reg_m"] = before.evaluation.scene.mae_reg_m;
      metrics["initial_model_mae_reg_m"] = initial_model.evaluation.scene.mae_reg_m;
    }
    WriteTextAtomically(ctx.Out("metrics.json"), metrics.dump(2) + "\n");
  }
};

}  // namespace

bool TileOutputsValid(const fs::path& out, const std::string& config_toml, std::string* why) {
  auto no = [&](std::string reason) {
    if (why) *why = std::move(reason);
    return false;
  };
  try {
    if (!fs::exists(out / "metrics.json")) return no("no metrics.json (the job did not finish)");
    if (!fs::exists(out / "job.toml") || ReadTextFile(out / "job.toml") != config_toml) {
      return no("job.toml differs from this run's configuration");
    }
    const json m = json::parse(ReadTextFile(out / "metrics.json"));
    if (m.value("format", "") != "satsplat-metrics") return no("metrics.json is not a satsplat metrics file");
    io::RasterFile(out / "dsm.tif").CheckReadable();
    const io::StoredModel model = io::ReadModelHdf5(out / "model.h5");
    if (model.surfels.size() != m.value("surfels", -1)) return no("model.h5 disagrees with metrics.json");
  } catch (const std::exception& e) {
    return no(e.what());
  }
  return true;
}

TileJobResult RunTileJob(const TileJobOptions& options) {
  options.config.Check();
  TileJobResult result;
  JobContext ctx;
  ctx.options = options;
  fs::create_directories(options.out);
  const std::string toml = options.config.ToToml();
  const fs::path job_toml = options.out / "job.toml";
  if (fs::exists(job_toml) && ReadTextFile(job_toml) != toml) {
    FailFile(job_toml.string(), "this folder holds a job with another configuration; use a new --out");
  }
  WriteTextAtomically(job_toml, toml);
  Prepare(ctx);
  InitialiseStage init;
  OptimiseStage optimise(&result);
  ExportStage exporter;
  result.complete = true;
  for (Stage* stage : std::vector<Stage*>{&init, &optimise, &exporter}) {
    if (stage->Complete(ctx)) {
      spdlog::info("{}: complete, skipped", stage->name());
      continue;
    }
    Timer t;
    spdlog::info("{}: running", stage->name());
    stage->Run(ctx);
    if (stage == &optimise && optimise.stopped()) {
      spdlog::info("optimise: stopped early at the requested iteration; rerun to resume");
      return result;
    }
    spdlog::info("{}: done in {:.1f} s", stage->name(), t.Seconds());
  }
  result.dsm = ctx.Out("dsm.tif");
  result.model_h5 = ctx.Out("model.h5");
  result.model_ply = ctx.Out("model.ply");
  result.metrics_json = ctx.Out("metrics.json");
  return result;
}

}  // namespace satsplat::jobs
