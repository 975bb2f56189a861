#include "tiling/plan.h"

#include <spdlog/spdlog.h>

#include <algorithm>
#include <cmath>
#include <nlohmann/json.hpp>
#include <set>

#include "geo/affine.h"
#include "geo/frame.h"
#include "geo/wgs84.h"
#include "io/raster.h"
#include "photogrammetry/coverage.h"
#include "util/atomic_file.h"
#include "util/error.h"

namespace satsplat::tiling {
namespace fs = std::filesystem;
using nlohmann::json;

namespace {

// Relative slack when a length is a whole number of grid cells (floating-point AOIs from JSON or GDAL).
constexpr double kCellSlack = 1e-6;
constexpr const char* kPlanFormatName = "satsplat-plan";

bool IsUtm(int epsg) { return geo::UtmZoneOfEpsg(epsg).has_value(); }

struct DsmFacts {
  int epsg = 0;
  UtmBox extent;
  double lo = 0, hi = 0;
};

DsmFacts ReadDsmFacts(const fs::path& path) {
  io::RasterFile f(path);
  const int epsg = io::ElevationUtmEpsg(f);  // a WGS 84 UTM zone and ellipsoidal heights, or FileError
  const auto g = f.georeference();
  const auto& gt = g->geotransform;
  if (gt[2] != 0 || gt[4] != 0 || gt[1] <= 0 || gt[5] >= 0) FailFile(path.string(), "is not a north-up grid");
  DsmFacts d;
  d.epsg = epsg;
  d.extent = {gt[0], gt[3] + gt[5] * f.height(), gt[0] + gt[1] * f.width(), gt[3]};
  // Heights from the DSM, row by row (a city DSM need not fit in memory).
  const auto nodata = f.nodata();
  d.lo = 1e300, d.hi = -1e300;
  for (int r = 0; r < f.height(); ++r) {
    const io::Image row = f.ReadWindow(0, r, f.width(), 1, {1});
    for (float v : row.data) {
      if (!std::isfinite(v) || (nodata && v == float(*nodata))) continue;
      d.lo = std::min(d.lo, double(v)), d.hi = std::max(d.hi, double(v));
    }
  }
  if (d.lo > d.hi) FailFile(path.string(), "holds no valid heights");
  if (!geo::PlausibleHeight(d.lo) || !geo::PlausibleHeight(d.hi)) {
    FailFile(path.string(),
             "holds heights from {} to {} m, outside the plausible range for the Earth [{}, {}] m (a unit or an "
             "unflagged nodata value?)",
             d.lo, d.hi, geo::kMinPlausibleHeightM, geo::kMaxPlausibleHeightM);
  }
  return d;
}

// Splits `cells` into n runs whose lengths differ by at most one: the start of run k.
int RunStart(int cells, int n, int k) {
  const int base = cells / n, rem = cells % n;
  return k * base + std::min(k, rem);
}

std::array<double, 4> BoxArray(const UtmBox& b) { return {b.e0, b.n0, b.e1, b.n1}; }

UtmBox BoxFromJson(const json& j, const std::string& file, const std::string& field) {
  if (!j.is_array() || j.size() != 4) FailFile(file, "'{}' must be [e0, n0, e1, n1]", field);
  for (const auto& v : j) {
    if (!v.is_number()) FailFile(file, "'{}' must hold numbers", field);
  }
  UtmBox b{j[0].get<double>(), j[1].get<double>(), j[2].get<double>(), j[3].get<double>()};
  if (!(b.e0 < b.e1 && b.n0 < b.n1)) FailFile(file, "'{}' is empty or inverted", field);
  return b;
}

bool Inside(const UtmBox& inner, const UtmBox& outer, double slack) {
  return inner.e0 >= outer.e0 - slack && inner.n0 >= outer.n0 - slack && inner.e1 <= outer.e1 + slack &&
         inner.n1 <= outer.n1 + slack;
}

}  // namespace

const Tile& Plan::Find(const std::string& id) const {
  for (const Tile& t : tiles) {
    if (t.id == id) return t;
  }
  Fail("the plan has no tile '{}'", id);
}

void PlanOptions::Check() const {
  if (!(tile_size_m > 0)) Fail("--tile-size must be positive (got {})", tile_size_m);
  if (!(grid_step_m > 0)) Fail("the grid step must be positive (got {})", grid_step_m);
  if (!(overlap_m >= 0 && overlap_m < tile_size_m)) {
    Fail("--overlap must lie in [0, tile size {}) (got {})", tile_size_m, overlap_m);
  }
  if (min_images < 1) Fail("the minimum number of images must be at least 1 (got {})", min_images);
  if (!(max_affine_residual_px > 0)) Fail("the affine residual limit must be positive");
  if (aoi && !(aoi->e0 < aoi->e1 && aoi->n0 < aoi->n1)) Fail("--aoi must be E0,N0,E1,N1 with E0 < E1, N0 < N1");
  if (heights && !(heights->first < heights->second)) Fail("--heights must be LO,HI with LO < HI");
  if (epsg && !IsUtm(*epsg)) Fail("--epsg {} is not a UTM zone (326zz or 327zz)", *epsg);
}

namespace {

// Snaps plan->aoi to whole cells and cuts it into tiles, each with the images that see it and their residuals.
void CutTiles(const io::Dataset& dataset, const geo::UtmZone& zone, Plan* out) {
  Plan& plan = *out;
  plan.tiles.clear();
  // Whole cells from the north-west corner (inwards, so that a DSM's extent stays covered).
  const double g = plan.grid_step_m;
  const int cells_x = int(std::floor(plan.aoi.Width() / g + kCellSlack));
  const int cells_y = int(std::floor(plan.aoi.Height() / g + kCellSlack));
  if (cells_x < 1 || cells_y < 1) Fail("the AOI is smaller than one {} m cell", g);
  plan.aoi.e1 = plan.aoi.e0 + cells_x * g;
  plan.aoi.n0 = plan.aoi.n1 - cells_y * g;
  plan.cols = std::max(1, int(std::ceil(plan.aoi.Width() / plan.tile_size_m - kCellSlack)));
  plan.rows = std::max(1, int(std::ceil(plan.aoi.Height() / plan.tile_size_m - kCellSlack)));
  plan.cols = std::min(plan.cols, cells_x), plan.rows = std::min(plan.rows, cells_y);
  const int half_overlap = int(std::ceil(0.5 * plan.overlap_m / g - kCellSlack));

  for (int r = 0; r < plan.rows; ++r)
    for (int c = 0; c < plan.cols; ++c) {
      Tile t;
      t.row = r, t.col = c;
      t.id = fmt::format("r{:03d}_c{:03d}", r, c);
      const int cx0 = RunStart(cells_x, plan.cols, c), cx1 = RunStart(cells_x, plan.cols, c + 1);
      const int cy0 = RunStart(cells_y, plan.rows, r), cy1 = RunStart(cells_y, plan.rows, r + 1);
      auto box = [&](int x0, int y0, int x1, int y1) {
        return UtmBox{plan.aoi.e0 + x0 * g, plan.aoi.n1 - y1 * g, plan.aoi.e0 + x1 * g, plan.aoi.n1 - y0 * g};
      };
      t.core = box(cx0, cy0, cx1, cy1);
      t.extent = box(std::max(0, cx0 - half_overlap), std::max(0, cy0 - half_overlap),
                     std::min(cells_x, cx1 + half_overlap), std::min(cells_y, cy1 + half_overlap));
      t.centre_e = 0.5 * (t.core.e0 + t.core.e1), t.centre_n = 0.5 * (t.core.n0 + t.core.n1);

      const geo::TileFrame frame(zone,
                                 Eigen::Vector3d(std::round(t.centre_e), std::round(t.centre_n), plan.h_min));
      const Eigen::Vector3d o = frame.origin();
      const geo::Box3 box3{{t.extent.e0 - o.x(), t.extent.n0 - o.y(), 0.0},
                           {t.extent.e1 - o.x(), t.extent.n1 - o.y(), plan.h_max - plan.h_min}};
      double worst = 0;
      std::string worst_name;
      for (const auto& im : dataset.images) {
        bool sees = true;
        for (int k = 0; k < 8 && sees; ++k) {
          const Eigen::Vector3d p((k & 1) ? box3.max.x() : box3.min.x(), (k & 2) ? box3.max.y() : box3.min.y(),
                                  (k & 4) ? box3.max.z() : box3.min.z());
          const Eigen::Vector2d px = im.rpc.Project(frame.LonLatHFromTile(p));
          sees = px.x() >= -0.5 && px.y() >= -0.5 && px.x() <= im.width - 0.5 && px.y() <= im.height - 0.5;
        }
        if (!sees) continue;
        const geo::AffineFit fit = geo::FitAffineCamera(im.rpc, frame, box3, im.width, im.height);
        t.images.push_back({im.name, fit.rms_px, fit.max_px});
        if (fit.max_px > worst) worst = fit.max_px, worst_name = im.name;
      }
      if (int(t.images.size()) < plan.min_images) {
        t.flags.push_back(fmt::format("only {} image(s) see the whole tile (at least {} needed)", t.images.size(),
                                      plan.min_images));
      }
      if (worst > plan.max_affine_residual_px) {
        t.flags.push_back(fmt::format("the affine camera of {} is off by {:.3f} px over the tile (at most {} px)",
                                      worst_name, worst, plan.max_affine_residual_px));
      }
      plan.tiles.push_back(std::move(t));
    }
}

}  // namespace

Plan MakePlan(const io::Dataset& dataset, const PlanOptions& options) {
  options.Check();
  if (dataset.images.empty()) FailFile(dataset.root.string(), "holds no images to plan with");
  Plan plan;
  plan.dataset = fs::absolute(dataset.root);
  plan.grid_step_m = options.grid_step_m;
  plan.tile_size_m = options.tile_size_m;
  plan.overlap_m = options.overlap_m;
  plan.min_images = options.min_images;
  plan.max_affine_residual_px = options.max_affine_residual_px;

  std::optional<DsmFacts> dsm;
  if (!options.dsm.empty()) dsm = ReadDsmFacts(options.dsm);

  // Zone.
  double lon = 0, lat = 0;
  for (const auto& im : dataset.images) lon += im.rpc.lon_offset, lat += im.rpc.lat_offset;
  lon /= double(dataset.images.size()), lat /= double(dataset.images.size());
  plan.epsg = options.epsg ? *options.epsg : dsm ? dsm->epsg : geo::UtmZoneOf(lon, lat).Epsg();
  if (dsm && dsm->epsg != plan.epsg) {
    FailFile(options.dsm.string(), "is in EPSG:{}, the plan's zone is EPSG:{}", dsm->epsg, plan.epsg);
  }
  const geo::UtmZone zone{plan.epsg % 100, plan.epsg < 32700};

  // Heights.
  if (options.heights) {
    plan.h_min = options.heights->first, plan.h_max = options.heights->second;
  } else if (dsm) {
    plan.h_min = dsm->lo - kDsmHeightMarginM, plan.h_max = dsm->hi + kDsmHeightMarginM;
  } else {
    const io::HeightRange h = io::HeightRangeOf(dataset.images);
    plan.h_min = h.lo, plan.h_max = h.hi;
    if (!h.from_metadata) {
      spdlog::warn(
          "plan: heights {:.0f}..{:.0f} m from the RPC offset; pass --dsm or --heights for the real range",
          plan.h_min, plan.h_max);
    }
  }

  // AOI: given, the DSM's extent, or the largest area on the grid that enough images see at every planned
  // height. In that last case, a tile needs min_images images that see all of it, not only each of its cells:
  // where images drop out at staggered edges, the count of images each cell needs is raised until every tile has
  // its images (at worst every image sees every cell, and so every tile).
  if (options.aoi) {
    plan.aoi = *options.aoi;
  } else if (dsm) {
    plan.aoi = dsm->extent;
  } else {
    const photogrammetry::CoverageGrid coverage(dataset.images, zone, plan.h_min, plan.h_max, plan.grid_step_m);
    const auto lacks_images = [&](const Tile& t) { return int(t.images.size()) < plan.min_images; };
    for (int k = plan.min_images; k <= coverage.images(); ++k) {
      const auto area = coverage.LargestAreaSeenBy(k);
      if (!area) break;
      Plan trial = plan;
      trial.aoi = *area;
      CutTiles(dataset, zone, &trial);
      const bool last = k == coverage.images();
      if (std::none_of(trial.tiles.begin(), trial.tiles.end(), lacks_images) || last) {
        if (k > plan.min_images) {
          spdlog::info(
              "plan: the AOI is the area {} images see at every height, so that every tile has {} images "
              "that see all of it",
              k, plan.min_images);
        }
        return trial;
      }
    }
    FailFile(dataset.root.string(), "no area is seen by {} images at every height of {:.0f}..{:.0f} m; pass --aoi",
             plan.min_images, plan.h_min, plan.h_max);
  }
  CutTiles(dataset, zone, &plan);
  return plan;
}

void WritePlan(const fs::path& path, const Plan& plan) {
  json tiles = json::array();
  for (const Tile& t : plan.tiles) {
    json images = json::array();
    for (const auto& im : t.images) {
      images.push_back(
          {{"name", im.name}, {"affine_rms_px", im.affine_rms_px}, {"affine_max_px", im.affine_max_px}});
    }
    tiles.push_back({{"id", t.id},
                     {"row", t.row},
                     {"col", t.col},
                     {"core", BoxArray(t.core)},
                     {"extent", BoxArray(t.extent)},
                     {"centre", {t.centre_e, t.centre_n}},
                     {"images", images},
                     {"flags", t.flags}});
  }
  const json j = {{"format", kPlanFormatName},
                  {"version", kPlanFormatVersion},
                  {"dataset", plan.dataset.string()},
                  {"epsg", plan.epsg},
                  {"aoi", BoxArray(plan.aoi)},
                  {"grid_step_m", plan.grid_step_m},
                  {"tile_size_m", plan.tile_size_m},
                  {"overlap_m", plan.overlap_m},
                  {"heights_m", {plan.h_min, plan.h_max}},
                  {"min_images", plan.min_images},
                  {"max_affine_residual_px", plan.max_affine_residual_px},
                  {"rows", plan.rows},
                  {"cols", plan.cols},
                  {"tiles", tiles}};
  WriteTextAtomically(path, j.dump(2) + "\n");
}

Plan ReadPlan(const fs::path& path) {
  const std::string file = path.string();
  json j;
  try {
    j = json::parse(ReadTextFile(path));
  } catch (const json::exception& e) {
    FailFile(file, "is not valid JSON: {}", e.what());
  }
  if (!j.is_object() || j.value("format", "") != kPlanFormatName) FailFile(file, "is not a satsplat plan");
  if (j.value("version", -1) != kPlanFormatVersion) {
    FailFile(file, "is a plan of version {}, this satsplat reads version {}", j.value("version", -1),
             kPlanFormatVersion);
  }
  Plan plan;
  try {
    plan.dataset = j.at("dataset").get<std::string>();
    plan.epsg = j.at("epsg").get<int>();
    plan.aoi = BoxFromJson(j.at("aoi"), file, "aoi");
    plan.grid_step_m = j.at("grid_step_m").get<double>();
    plan.tile_size_m = j.at("tile_size_m").get<double>();
    plan.overlap_m = j.at("overlap_m").get<double>();
    plan.h_min = j.at("heights_m").at(0).get<double>();
    plan.h_max = j.at("heights_m").at(1).get<double>();
    plan.min_images = j.at("min_images").get<int>();
    plan.max_affine_residual_px = j.at("max_affine_residual_px").get<double>();
    plan.rows = j.at("rows").get<int>();
    plan.cols = j.at("cols").get<int>();
    std::set<std::string> ids;
    for (const json& tj : j.at("tiles")) {
      Tile t;
      t.id = tj.at("id").get<std::string>();
      t.row = tj.at("row").get<int>();
      t.col = tj.at("col").get<int>();
      t.core = BoxFromJson(tj.at("core"), file, "tiles[" + t.id + "].core");
      t.extent = BoxFromJson(tj.at("extent"), file, "tiles[" + t.id + "].extent");
      t.centre_e = tj.at("centre").at(0).get<double>();
      t.centre_n = tj.at("centre").at(1).get<double>();
      for (const json& ij : tj.at("images")) {
        t.images.push_back({ij.at("name").get<std::string>(), ij.at("affine_rms_px").get<double>(),
                            ij.at("affine_max_px").get<double>()});
      }
      t.flags = tj.at("flags").get<std::vector<std::string>>();
      if (t.id.empty() || t.id.find('/') != std::string::npos || t.id.find("..") != std::string::npos) {
        FailFile(file, "tile id '{}' is not a plain folder name", t.id);
      }
      if (!ids.insert(t.id).second) FailFile(file, "tile id '{}' appears twice", t.id);
      const double slack = 1e-6 * std::max(1.0, plan.tile_size_m);
      if (!Inside(t.core, t.extent, slack) || !Inside(t.extent, plan.aoi, slack)) {
        FailFile(file, "tile '{}': its core must lie in its extent and its extent in the AOI", t.id);
      }
      plan.tiles.push_back(std::move(t));
    }
  } catch (const json::exception& e) {
    FailFile(file, "has a missing or mistyped field: {}", e.what());
  }
  if (!IsUtm(plan.epsg)) FailFile(file, "epsg {} is not a UTM zone", plan.epsg);
  if (plan.tiles.empty()) FailFile(file, "plans no tiles");
  return plan;
}

}  // namespace satsplat::tiling
