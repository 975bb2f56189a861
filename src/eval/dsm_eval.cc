#include "eval/dsm_eval.h"

#include <gdal.h>
#include <ogr_spatialref.h>
#include <spdlog/spdlog.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <memory>
#include <sstream>

#include "geo/wgs84.h"
#include "io/dataset.h"
#include "io/quicklook.h"
#include "util/error.h"

namespace satsplat::eval {
namespace fs = std::filesystem;

namespace {

constexpr float kNaN = std::numeric_limits<float>::quiet_NaN();
// A sample position within 1e-6 px of a pixel centre is that pixel centre: grids that agree up to floating-point
// rounding are copied, not interpolated.
constexpr double kGridSnapPx = 1e-6;
// Two pixel sizes (or a box offset in pixels) closer than this relative / absolute tolerance are equal.
constexpr double kGridTolerance = 1e-6;
// A box corner within 1e-3 px of a ground-truth pixel corner is aligned with it (DSM.txt files carry a few
// decimals).
constexpr double kBoxAlignPx = 1e-3;

using SrsPtr = std::unique_ptr<OGRSpatialReference>;

SrsPtr ToSrs(const io::GeoReference& g, const fs::path& path) {
  if (g.wkt.empty() && g.epsg == 0) return nullptr;
  auto srs = std::make_unique<OGRSpatialReference>();
  const OGRErr err = !g.wkt.empty() ? srs->importFromWkt(g.wkt.c_str()) : srs->importFromEPSG(g.epsg);
  if (err != OGRERR_NONE) FailFile(path.string(), "has a CRS that GDAL cannot interpret");
  srs->SetAxisMappingStrategy(OAMS_TRADITIONAL_GIS_ORDER);  // x = easting / longitude
  return srs;
}

struct TransformDeleter {
  void operator()(OGRCoordinateTransformation* t) const { OGRCoordinateTransformation::DestroyCT(t); }
};
using TransformPtr = std::unique_ptr<OGRCoordinateTransformation, TransformDeleter>;

// A raster on disk (band 1) with its georeferencing, to be sampled onto a target grid.
struct Source {
  fs::path path;
  int width = 0, height = 0;
  std::optional<double> nodata;
  std::array<double, 6> geotransform{};
  const OGRSpatialReference* srs = nullptr;
};

struct Target {
  std::array<double, 6> geotransform{};
  int width = 0, height = 0;
  const OGRSpatialReference* srs = nullptr;
  std::string name;  // for messages
};

struct Sampled {
  std::vector<float> values;
  std::vector<std::uint8_t> inside;  // the sample position fell on the source raster
  bool reprojected = false;
  bool resampled = false;
};

double Snap(double x) {
  const double r = std::round(x);
  return std::abs(x - r) < kGridSnapPx ? r : x;
}

struct DatasetCloser {
  void operator()(void* ds) const {
    if (ds) GDALClose(static_cast<GDALDatasetH>(ds));
  }
};

// Band 1 of a pixel window, with the declared nodata and non-finite values as NaN. Only the window is read,
// so a city-wide prediction costs the memory of the box, not of the city.
std::vector<float> ReadWindow(const Source& src, int x0, int y0, int width, int height) {
  CPLErrorReset();
  const std::unique_ptr<void, DatasetCloser> ds(GDALOpen(src.path.c_str(), GA_ReadOnly));
  if (!ds) FailFile(src.path.string(), "cannot open as a raster: {}", CPLGetLastErrorMsg());
  std::vector<float> z(static_cast<std::size_t>(width) * height);
  if (GDALRasterIO(GDALGetRasterBand(static_cast<GDALDatasetH>(ds.get()), 1), GF_Read, x0, y0, width, height,
                   z.data(), width, height, GDT_Float32, 0, 0) != CE_None) {
    FailFile(src.path.string(), "cannot read {}x{} pixels at ({}, {}): {}", width, height, x0, y0,
             CPLGetLastErrorMsg());
  }
  for (float& v : z) {
    if (!std::isfinite(v) || (src.nodata && std::isfinite(*src.nodata) && v == static_cast<float>(*src.nodata))) {
      v = kNaN;
    }
  }
  return z;
}

// Samples the source at the target's pixel centres (through the CRS transformation when the CRSs differ):
// bilinear or nearest, reading only the source window that the positions cover.
Sampled SampleOnto(const Source& src, const Target& dst, bool nearest) {
  Sampled out;
  const std::size_t n = static_cast<std::size_t>(dst.width) * dst.height;
  out.values.assign(n, kNaN);
  out.inside.assign(n, 0);
  std::array<double, 6> inv{};
  if (!GDALInvGeoTransform(const_cast<double*>(src.geotransform.data()), inv.data())) {
    FailFile(src.path.string(), "has a degenerate geotransform");
  }
  TransformPtr transform;
  if (src.srs && dst.srs && !src.srs->IsSame(dst.srs)) {
    transform.reset(OGRCreateCoordinateTransformation(dst.srs, src.srs));
    if (!transform) {
      FailFile(src.path.string(), "its CRS cannot be transformed to the CRS of {}: {}", dst.name,
               CPLGetLastErrorMsg());
    }
    out.reprojected = true;
  }
  // Source pixel-centre coordinates (x = col, y = row) of every target pixel that falls on the source.
  std::vector<double> px(n), py(n);
  double xmin = std::numeric_limits<double>::infinity(), ymin = xmin, xmax = -xmin, ymax = -xmin;
  std::vector<double> xs(static_cast<std::size_t>(dst.width)), ys(xs.size());
  std::vector<int> ok(xs.size());
  const auto& g = dst.geotransform;
  for (int r = 0; r < dst.height; ++r) {
    for (int c = 0; c < dst.width; ++c) {
      xs[c] = g[0] + (c + 0.5) * g[1] + (r + 0.5) * g[2];
      ys[c] = g[3] + (c + 0.5) * g[4] + (r + 0.5) * g[5];
      ok[c] = 1;
    }
    if (transform) transform->Transform(dst.width, xs.data(), ys.data(), nullptr, ok.data());
    for (int c = 0; c < dst.width; ++c) {
      if (!ok[c]) continue;
      const double x = Snap(inv[0] + inv[1] * xs[c] + inv[2] * ys[c] - 0.5);
      const double y = Snap(inv[3] + inv[4] * xs[c] + inv[5] * ys[c] - 0.5);
      if (!(x >= -0.5 && y >= -0.5 && x <= src.width - 0.5 && y <= src.height - 0.5)) continue;
      const std::size_t i = static_cast<std::size_t>(r) * dst.width + c;
      out.inside[i] = 1;
      px[i] = x;
      py[i] = y;
      xmin = std::min(xmin, x);
      xmax = std::max(xmax, x);
      ymin = std::min(ymin, y);
      ymax = std::max(ymax, y);
      if (x != std::floor(x) || y != std::floor(y)) out.resampled = true;
    }
  }
  if (!(xmin <= xmax)) return out;  // nothing falls on the source
  // Every neighbour a sample can read: from floor(min) - 1 (nearest rounds down to it) to floor(max) + 1.
  const int x0 = std::max(0, static_cast<int>(std::floor(xmin)) - 1);
  const int y0 = std::max(0, static_cast<int>(std::floor(ymin)) - 1);
  const int x1 = std::min(src.width - 1, static_cast<int>(std::floor(xmax)) + 1);
  const int y1 = std::min(src.height - 1, static_cast<int>(std::floor(ymax)) + 1);
  const int ww = x1 - x0 + 1, wh = y1 - y0 + 1;
  const std::vector<float> z = ReadWindow(src, x0, y0, ww, wh);
  for (std::size_t i = 0; i < n; ++i) {
    if (!out.inside[i]) continue;
    const double x = px[i] - x0, y = py[i] - y0;
    if (nearest) {
      const int col = std::clamp(static_cast<int>(std::lround(x)), 0, ww - 1);
      const int row = std::clamp(static_cast<int>(std::lround(y)), 0, wh - 1);
      out.values[i] = z[static_cast<std::size_t>(row) * ww + col];
    } else {
      out.values[i] = SampleBilinear(z.data(), ww, wh, x, y);
    }
  }
  return out;
}

void CheckNorthUp(const std::array<double, 6>& g, const fs::path& path) {
  if (g[2] != 0 || g[4] != 0 || !(g[1] > 0) || !(g[5] < 0)) {
    FailFile(path.string(),
             "is not a north-up raster (geotransform {}, {}, {}, {}, {}, {}); the ground truth must be", g[0],
             g[1], g[2], g[3], g[4], g[5]);
  }
}

bool Near(double a, double b) { return std::abs(a - b) <= kGridTolerance * std::max(1.0, std::abs(b)); }

// Band 1 as floats with the declared nodata and non-finite values as NaN.
std::vector<float> ReadPlane(const io::RasterFile& file) {
  io::Image img = file.Read({1});
  const std::optional<double> nodata = file.nodata();
  for (float& v : img.data) {
    if (!std::isfinite(v) || (nodata && std::isfinite(*nodata) && v == static_cast<float>(*nodata))) v = kNaN;
  }
  return std::move(img.data);
}

std::int64_t CountFinite(const std::vector<float>& v) {
  std::int64_t n = 0;
  for (const float x : v) n += std::isfinite(x);
  return n;
}

nlohmann::json Number(double v) { return std::isfinite(v) ? nlohmann::json(v) : nlohmann::json(nullptr); }

nlohmann::json Triple(const std::array<double, 3>& a) { return {Number(a[0]), Number(a[1]), Number(a[2])}; }

nlohmann::json ScoreJson(const DsmScore& s) {
  return {{"mae_reg_m", Number(s.mae_reg_m)},
          {"mae_m", Number(s.mae_m)},
          {"offset_m", Triple(s.offset_m)},
          {"offset_px", {Number(s.offset_px.u), Number(s.offset_px.v)}},
          {"rmse_m", Number(s.rmse_m)},
          {"median_ae_m", Number(s.median_ae_m)},
          {"completeness", Number(s.completeness)},
          {"bias_m", Number(s.bias_m)},
          {"evaluated_pixels", s.evaluated_pixels},
          {"scored_pixels", s.scored_pixels}};
}

}  // namespace

float SampleBilinear(const float* z, int width, int height, double x, double y) {
  const double fx = std::floor(x), fy = std::floor(y);
  const int c0 = static_cast<int>(fx), r0 = static_cast<int>(fy);
  const double ax = x - fx, ay = y - fy;
  const double w[4] = {(1 - ax) * (1 - ay), ax * (1 - ay), (1 - ax) * ay, ax * ay};
  const int cs[4] = {c0, c0 + 1, c0, c0 + 1}, rs[4] = {r0, r0, r0 + 1, r0 + 1};
  double sum = 0;
  for (int k = 0; k < 4; ++k) {
    if (w[k] == 0) continue;
    if (cs[k] < 0 || rs[k] < 0 || cs[k] >= width || rs[k] >= height) return kNaN;
    const float v = z[static_cast<std::size_t>(rs[k]) * width + cs[k]];
    if (!std::isfinite(v)) return kNaN;
    sum += w[k] * v;
  }
  return static_cast<float>(sum);
}

DsmPair LoadDsmPair(const DsmEvalInputs& in, const DsmScoreOptions& options, DsmEvalGrid* grid_out) {
  options.Check();
  io::InitGdal();
  DsmEvalGrid grid;

  // Ground truth and its box.
  const io::RasterFile gt_file(in.gt);
  const std::optional<io::GeoReference> gt_geo = gt_file.georeference();
  int col0 = 0, row0 = 0;
  if (in.gt_txt) {
    const io::DsmGridInfo box = io::ReadDsmTxt(*in.gt_txt);
    grid.width = grid.height = box.size;
    grid.box.geotransform = {box.easting, box.gsd, 0, box.northing + box.size * box.gsd, 0, -box.gsd};
    if (gt_geo) {
      const auto& g = gt_geo->geotransform;
      CheckNorthUp(g, in.gt);
      if (!Near(g[1], box.gsd) || !Near(-g[5], box.gsd)) {
        FailFile(in.gt_txt->string(), "GSD {} m differs from the pixel size {} x {} m of {}", box.gsd, g[1], -g[5],
                 in.gt.string());
      }
      const double c = (grid.box.geotransform[0] - g[0]) / g[1];
      const double r = (grid.box.geotransform[3] - g[3]) / g[5];
      if (std::abs(c - std::round(c)) > kBoxAlignPx || std::abs(r - std::round(r)) > kBoxAlignPx) {
        FailFile(in.gt_txt->string(), "box corner is not on a pixel corner of {} (offset {:.3f}, {:.3f} px)",
                 in.gt.string(), c, r);
      }
      col0 = static_cast<int>(std::lround(c));
      row0 = static_cast<int>(std::lround(r));
      if (col0 < 0 || row0 < 0 || col0 + box.size > gt_file.width() || row0 + box.size > gt_file.height()) {
        FailFile(in.gt_txt->string(), "box ({} px from {:.2f}, {:.2f}) is not inside the extent of {}", box.size,
                 box.easting, box.northing, in.gt.string());
      }
      grid.box.epsg = gt_geo->epsg;
      grid.box.wkt = gt_geo->wkt;
    } else if (gt_file.width() != box.size || gt_file.height() != box.size) {
      FailFile(in.gt.string(), "has no georeference and its size {}x{} differs from the {} px box of {}",
               gt_file.width(), gt_file.height(), box.size, in.gt_txt->string());
    }
  } else {
    if (!gt_geo) FailFile(in.gt.string(), "has no georeference (geotransform); give the box with --gt-txt");
    CheckNorthUp(gt_geo->geotransform, in.gt);
    grid.box = *gt_geo;
    grid.width = gt_file.width();
    grid.height = gt_file.height();
  }

  DsmPair pair;
  pair.width = grid.width;
  pair.height = grid.height;
  pair.pixel_x_m = grid.box.geotransform[1];
  pair.pixel_y_m = -grid.box.geotransform[5];
  pair.margin_px = RequiredMarginPx(options, pair.pixel_x_m, pair.pixel_y_m);
  {
    const std::vector<float> full = ReadPlane(gt_file);
    pair.gt.resize(static_cast<std::size_t>(pair.width) * pair.height);
    for (int r = 0; r < pair.height; ++r) {
      for (int c = 0; c < pair.width; ++c) {
        pair.gt[static_cast<std::size_t>(r) * pair.width + c] =
            full[static_cast<std::size_t>(r + row0) * gt_file.width() + c + col0];
      }
    }
  }
  if (CountFinite(pair.gt) == 0) FailFile(in.gt.string(), "has no valid pixel in the evaluation box (all nodata)");

  // Prediction, sampled onto the box extended by the search margin.
  const io::RasterFile pred_file(in.pred);
  const std::optional<io::GeoReference> pred_geo = pred_file.georeference();
  if (!pred_geo) {
    FailFile(in.pred.string(), "has no georeference (geotransform): cannot place it on the ground-truth grid");
  }
  const SrsPtr gt_srs = ToSrs(grid.box, in.gt);
  // Offsets, the search radius and the hill-shade are in metres: the ground truth must be on a metric grid.
  if (gt_srs && (gt_srs->IsGeographic() || std::abs(gt_srs->GetLinearUnits() - 1.0) > kGridTolerance)) {
    FailFile(in.gt.string(), "is not in a projected CRS in metres ({}); reproject it to UTM first",
             gt_srs->GetName() ? gt_srs->GetName() : "unnamed CRS");
  }
  const SrsPtr pred_srs = ToSrs(*pred_geo, in.pred);
  if (!gt_srs && !pred_srs) {
    spdlog::warn("neither {} nor {} has a CRS: assuming they share one", in.gt.string(), in.pred.string());
  } else if (!gt_srs || !pred_srs) {
    spdlog::warn("{} has no CRS: assuming the CRS of {}", (!gt_srs ? in.gt : in.pred).string(),
                 (!gt_srs ? in.pred : in.gt).string());
  }
  const Source pred_src{
      in.pred, pred_file.width(), pred_file.height(), pred_file.nodata(), pred_geo->geotransform, pred_srs.get()};
  const int m = pair.margin_px;
  Target ext;
  ext.geotransform = grid.box.geotransform;
  ext.geotransform[0] -= m * pair.pixel_x_m;
  ext.geotransform[3] += m * pair.pixel_y_m;
  ext.width = pair.pred_width();
  ext.height = pair.pred_height();
  ext.srs = gt_srs.get();
  ext.name = in.gt.string();
  Sampled pred = SampleOnto(pred_src, ext, /*nearest=*/false);
  grid.pred_reprojected = pred.reprojected;
  grid.pred_resampled = pred.resampled || pred.reprojected;
  pair.pred = std::move(pred.values);
  std::int64_t inside = 0, valid_over_gt = 0;
  for (int r = 0; r < pair.height; ++r) {
    for (int c = 0; c < pair.width; ++c) {
      inside += pred.inside[static_cast<std::size_t>(r + m) * ext.width + c + m];
      valid_over_gt +=
          std::isfinite(pair.gt[static_cast<std::size_t>(r) * pair.width + c]) && std::isfinite(pair.PredAt(r, c));
    }
  }
  if (inside == 0) FailFile(in.pred.string(), "does not overlap the ground-truth box of {}", in.gt.string());
  if (valid_over_gt == 0) {
    FailFile(in.pred.string(), "has only nodata over the valid ground truth of {}", in.gt.string());
  }
  // Heights no place on the Earth has (a unit or an unflagged fill value) would give a score that means nothing.
  for (const auto& [path, values] :
       {std::pair<const std::filesystem::path*, const std::vector<float>*>{&in.gt, &pair.gt},
        {&in.pred, &pair.pred}}) {
    for (float v : *values) {
      if (std::isfinite(v) && !geo::PlausibleHeight(v)) {
        FailFile(path->string(),
                 "holds a height of {} m, outside the plausible range for the Earth [{}, {}] m (a unit or an "
                 "unflagged nodata value?)",
                 v, geo::kMinPlausibleHeightM, geo::kMaxPlausibleHeightM);
      }
    }
  }

  // Classes onto the box, nearest neighbour.
  if (in.cls) {
    const io::RasterFile cls_file(*in.cls);
    const std::optional<io::GeoReference> cls_geo = cls_file.georeference();
    std::vector<float> classes;
    if (cls_geo) {
      const SrsPtr cls_srs = ToSrs(*cls_geo, *in.cls);
      const Source cls_src{*in.cls,           cls_file.width(),      cls_file.height(),
                           cls_file.nodata(), cls_geo->geotransform, cls_srs.get()};
      Target box{grid.box.geotransform, grid.width, grid.height, gt_srs.get(), in.gt.string()};
      Sampled s = SampleOnto(cls_src, box, /*nearest=*/true);
      if (std::find(s.inside.begin(), s.inside.end(), 1) == s.inside.end()) {
        FailFile(in.cls->string(), "does not overlap the ground-truth box of {}", in.gt.string());
      }
      classes = std::move(s.values);
    } else if (cls_file.width() == grid.width && cls_file.height() == grid.height) {
      classes = ReadPlane(cls_file);
    } else if (cls_file.width() == gt_file.width() && cls_file.height() == gt_file.height()) {
      const std::vector<float> full = ReadPlane(cls_file);
      classes.resize(pair.gt.size());
      for (int r = 0; r < pair.height; ++r) {
        for (int c = 0; c < pair.width; ++c) {
          classes[static_cast<std::size_t>(r) * pair.width + c] =
              full[static_cast<std::size_t>(r + row0) * gt_file.width() + c + col0];
        }
      }
    } else {
      FailFile(in.cls->string(), "has no georeference and its size {}x{} matches neither the box nor {}",
               cls_file.width(), cls_file.height(), in.gt.string());
    }
    pair.water.assign(classes.size(), 0);
    pair.building.assign(classes.size(), 0);
    std::int64_t usable = 0;
    for (std::size_t i = 0; i < classes.size(); ++i) {
      const long k = std::isfinite(classes[i]) ? std::lround(classes[i]) : -1;
      pair.water[i] = k == io::kLasWater;
      pair.building[i] = k == io::kLasBuilding;
      usable += std::isfinite(pair.gt[i]) && !pair.water[i];
    }
    if (usable == 0) {
      FailFile(in.cls->string(), "every valid ground-truth pixel is water (class {})", int(io::kLasWater));
    }
  }
  if (grid_out) *grid_out = grid;
  return pair;
}

DsmReport EvaluateDsmFiles(const DsmEvalInputs& inputs, const DsmScoreOptions& options) {
  DsmReport report;
  report.inputs = inputs;
  report.options = options;
  report.pair = LoadDsmPair(inputs, options, &report.grid);
  try {
    report.evaluation = EvaluateDsm(report.pair, options);
  } catch (const FileError&) {
    throw;
  } catch (const Error& e) {
    FailFile(inputs.pred.string(), "{}", e.what());
  }
  return report;
}

nlohmann::json ToJson(const DsmReport& r) {
  const DsmEvaluation& ev = r.evaluation;
  nlohmann::json j = ScoreJson(ev.scene);
  j["pred"] = r.inputs.pred.string();
  j["gt"] = r.inputs.gt.string();
  j["gt_txt"] = r.inputs.gt_txt ? nlohmann::json(r.inputs.gt_txt->string()) : nlohmann::json(nullptr);
  j["cls"] = r.inputs.cls ? nlohmann::json(r.inputs.cls->string()) : nlohmann::json(nullptr);
  j["buildings"] = ev.buildings ? ScoreJson(*ev.buildings) : nlohmann::json(nullptr);
  j["near_buildings"] = ev.near_buildings ? ScoreJson(*ev.near_buildings) : nlohmann::json(nullptr);
  j["open_ground"] = ev.open_ground ? ScoreJson(*ev.open_ground) : nlohmann::json(nullptr);
  j["dsmr"] = {{"mae_m", Number(ev.dsmr.mae_m)},
               {"offset_m", Triple(ev.dsmr.offset_m)},
               {"offset_px", {ev.dsmr.offset_px.u, ev.dsmr.offset_px.v}},
               {"scored_pixels", ev.dsmr.scored_pixels}};
  const auto& g = r.grid.box.geotransform;
  j["grid"] = {{"width", r.grid.width},
               {"height", r.grid.height},
               {"pixel_size_m", {g[1], -g[5]}},
               {"upper_left_m", {g[0], g[3]}},
               {"epsg", r.grid.box.epsg},
               {"pred_reprojected", r.grid.pred_reprojected},
               {"pred_resampled", r.grid.pred_resampled}};
  j["settings"] = {{"error_clip_m", r.options.error_clip_m},
                   {"search_radius_m", r.options.search_radius_m},
                   {"completeness_threshold_m", r.options.completeness_threshold_m},
                   {"subpixel", r.options.subpixel},
                   {"subpixel_step_px", r.options.subpixel_step_px},
                   {"buildings_offset", r.options.buildings_own_offset ? "own" : "scene"},
                   {"near_building_m", r.options.near_building_m}};
  return j;
}

std::string ToText(const DsmReport& r) {
  const DsmScore& s = r.evaluation.scene;
  std::ostringstream out;
  out << fmt::format("DSM evaluation of {} against {} ({} x {} px at {:g} m)\n", r.inputs.pred.string(),
                     r.inputs.gt.string(), r.grid.width, r.grid.height, r.pair.pixel_x_m);
  const auto line = [&](const char* name, const DsmScore& d) {
    out << fmt::format(
        "  {:<10} MAE_reg {:.3f} m  MAE {:.3f} m  RMSE {:.3f} m  median {:.3f} m  completeness {:.3f}  bias "
        "{:+.3f} m\n",
        name, d.mae_reg_m, d.mae_m, d.rmse_m, d.median_ae_m, d.completeness, d.bias_m);
  };
  line("scene", s);
  out << fmt::format("  {:<10} offset dx {:+.3f} m (east)  dy {:+.3f} m (north)  dz {:+.3f} m\n", "",
                     s.offset_m[0], s.offset_m[1], s.offset_m[2]);
  out << fmt::format("  {:<10} {} of {} valid ground-truth pixels scored; errors clipped to +-{:g} m\n", "",
                     s.scored_pixels, s.evaluated_pixels, r.options.error_clip_m);
  if (r.evaluation.buildings) line("buildings", *r.evaluation.buildings);
  if (r.evaluation.near_buildings) line("near bldg", *r.evaluation.near_buildings);
  if (r.evaluation.open_ground) line("open", *r.evaluation.open_ground);
  const DsmrScore& d = r.evaluation.dsmr;
  out << fmt::format("  {:<10} MAE {:.3f} m at dx {:+.2f} dy {:+.2f} dz {:+.3f} m (Sat-NeRF / EOGS score)\n",
                     "dsmr", d.mae_m, d.offset_m[0], d.offset_m[1], d.offset_m[2]);
  return out.str();
}

DsmQuicklookPaths WriteDsmQuicklooks(const DsmReport& r, const fs::path& out_dir, const std::string& stem) {
  std::error_code ec;
  fs::create_directories(out_dir, ec);
  if (ec) FailFile(out_dir.string(), "cannot create the quicklook folder: {}", ec.message());
  DsmQuicklookPaths paths{out_dir / (stem + "_error.png"), out_dir / (stem + "_dsm.png")};
  const DsmPair& p = r.pair;
  io::WritePng(paths.error_png,
               io::ErrorQuicklook(r.evaluation.registered_error, p.width, p.height, p.pixel_x_m, kErrorMapRangeM));
  std::vector<float> pred(p.gt.size());
  for (int row = 0; row < p.height; ++row) {
    for (int col = 0; col < p.width; ++col)
      pred[static_cast<std::size_t>(row) * p.width + col] = p.PredAt(row, col);
  }
  io::ReliefOptions relief;
  relief.low_m = io::Percentile(p.gt, relief.low_percentile);
  relief.high_m = io::Percentile(p.gt, relief.high_percentile);
  io::WritePng(paths.dsm_png, io::HeightQuicklook(pred, p.width, p.height, p.pixel_x_m, p.pixel_y_m, relief));
  return paths;
}

}  // namespace satsplat::eval
