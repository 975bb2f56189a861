#include "jobs/model_dsm.h"

#include <fmt/format.h>

#include <Eigen/Geometry>
#include <cmath>
#include <vector>

#include "io/raster.h"
#include "photogrammetry/dsm_to_surfels.h"
#include "splat/rasterizer.h"
#include "util/memory.h"

namespace satsplat::jobs {
namespace fs = std::filesystem;

fs::path ModelDsmMaskPath(const fs::path& dsm_path) {
  return dsm_path.parent_path() / (dsm_path.stem().string() + "_mask" + dsm_path.extension().string());
}

ModelDsmStats WriteModelDsm(const JobContext& ctx, const optim::SceneModel& model, const fs::path& path) {
  const JobConfig& cfg = ctx.options.config;
  const double g = cfg.exports.dsm_gsd_m;
  // Floats per cell the grid takes at once: the render's alpha, median and a working layer, the DSM, its mask.
  constexpr double kFloatsPerCell = 5;
  const double cells = std::round((ctx.x1 - ctx.x0) / g) * std::round((ctx.y1 - ctx.y0) / g);
  CheckAllocation(path.string(), cells * kFloatsPerCell * sizeof(float),
                  fmt::format("the model DSM grid of {:.0f} cells at {} m", cells, g));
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
  photogrammetry::DsmGrid grid;
  grid.dsm = io::Image(w, h, 1, kDsmNodata);
  grid.nodata = kDsmNodata;
  grid.gsd = g;
  ModelDsmStats stats;
  stats.cells = std::int64_t(w) * h;
  for (int r = 0; r < h; ++r)
    for (int c = 0; c < w; ++c) {
      if (out.alpha.at(0, r, c) > kDsmMinAlpha) {
        grid.dsm.at(0, r, c) = out.median.at(0, r, c) + float(ctx.frame->origin().z());
        ++stats.measured;
      }
    }
  io::Image mask(w, h, 1, float(kDsmMaskMeasured));
  for (int r = 0; r < h; ++r)
    for (int c = 0; c < w; ++c)
      if (!grid.Valid(r, c)) mask.at(0, r, c) = float(kDsmMaskEmpty);
  if (cfg.exports.fill_holes) {
    stats.filled = photogrammetry::FillDsmHoles(&grid);
    for (int r = 0; r < h; ++r)
      for (int c = 0; c < w; ++c)
        if (mask.at(0, r, c) == float(kDsmMaskEmpty) && grid.Valid(r, c)) mask.at(0, r, c) = float(kDsmMaskFilled);
  }
  io::GeoTiffOptions go;
  go.nodata = kDsmNodata;
  go.georeference =
      io::GeoReference{{ctx.frame->origin().x() + ctx.x0, g, 0, ctx.frame->origin().y() + ctx.y1, 0, -g},
                       ctx.frame->zone().Epsg(),
                       ""};
  io::WriteGeoTiff(path, grid.dsm, go);
  io::GeoTiffOptions mo = go;
  mo.type = io::SampleType::kByte;
  mo.nodata.reset();
  mo.metadata["SATSPLAT_MASK"] =
      fmt::format("{} measured (alpha > {}), {} filled ({}), {} no value", kDsmMaskMeasured, kDsmMinAlpha,
                  kDsmMaskFilled, kDsmFillMethod, kDsmMaskEmpty);
  io::WriteGeoTiff(ModelDsmMaskPath(path), mask, mo);
  return stats;
}

}  // namespace satsplat::jobs
