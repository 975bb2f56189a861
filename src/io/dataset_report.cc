#include "io/dataset_report.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <nlohmann/json.hpp>

#include "geo/affine.h"
#include "geo/frame.h"
#include "geo/sun.h"
#include "io/raster.h"
#include "util/error.h"

namespace satsplat::io {
namespace {

struct AltitudeRange {
  double min = 0, max = 0;
  std::string source;
};

std::optional<AltitudeRange> TruthDsmRange(const Dataset& ds) {
  if (!ds.truth_dsm) return std::nullopt;
  RasterFile f(*ds.truth_dsm);
  const Image dsm = f.Read({1});
  const auto nodata = f.nodata();
  double lo = INFINITY, hi = -INFINITY;
  for (float v : dsm.data) {
    if (!std::isfinite(v) || (nodata && v == *nodata)) continue;
    lo = std::min(lo, double(v));
    hi = std::max(hi, double(v));
  }
  if (!(lo <= hi)) return std::nullopt;
  return AltitudeRange{lo, hi, "truth DSM"};
}

AltitudeRange RangeOf(const SatImage& im, const std::optional<AltitudeRange>& truth) {
  if (im.min_alt_m && im.max_alt_m) return {*im.min_alt_m, *im.max_alt_m, "metadata"};
  if (truth) return *truth;
  return {im.rpc.alt_offset - kDefaultHeightHalfRangeM, im.rpc.alt_offset + kDefaultHeightHalfRangeM,
          "RPC default"};
}

std::optional<double> Opt(const std::optional<double>& v) { return v; }

}  // namespace

DatasetReport BuildDatasetReport(const Dataset& ds) {
  DatasetReport r;
  r.root = ds.root.string();
  r.layout = LayoutName(ds.layout);
  r.aoi = ds.aoi;
  const auto truth = TruthDsmRange(ds);

  // Footprints first: they give the area's centre and so its frame.
  std::vector<AltitudeRange> ranges;
  for (const SatImage& im : ds.images) {
    ImageReport ir;
    ir.name = im.name;
    ir.width = im.width;
    ir.height = im.height;
    if (im.acquisition_time) ir.acquisition_time = im.acquisition_time->Iso8601();
    ir.sun_azimuth_deg = Opt(im.sun_azimuth_deg);
    ir.sun_elevation_deg = Opt(im.sun_elevation_deg);
    const AltitudeRange range = RangeOf(im, truth);
    ranges.push_back(range);
    ir.min_alt_m = range.min;
    ir.max_alt_m = range.max;
    ir.altitude_source = range.source;
    ir.footprint_height_m = 0.5 * (range.min + range.max);
    // Outer corners of the image in the RPC convention (pixel centres at integers).
    const double w = im.width, h = im.height;
    const Eigen::Vector2d corners[4] = {{-0.5, -0.5}, {w - 0.5, -0.5}, {w - 0.5, h - 0.5}, {-0.5, h - 0.5}};
    try {
      for (const auto& c : corners) ir.footprint_lonlat.push_back(im.rpc.Localize(c, ir.footprint_height_m));
    } catch (const Error& e) {
      FailFile(im.metadata_path.string(), "{}", e.what());
    }
    r.images.push_back(std::move(ir));
  }
  Eigen::Vector2d centre = Eigen::Vector2d::Zero();
  for (const auto& ir : r.images) {
    for (const auto& c : ir.footprint_lonlat) centre += c;
  }
  centre /= double(4 * r.images.size());
  r.centre_lonlat = centre;
  double mid_alt = 0;
  for (const auto& a : ranges) mid_alt += 0.5 * (a.min + a.max) / double(ranges.size());
  const geo::TileFrame frame = geo::TileFrame::AtLonLat(centre.x(), centre.y(), mid_alt);
  r.utm_zone = frame.zone().Name();

  std::vector<Eigen::Vector3d> views;  // towards each satellite at the area's centre, ENU
  for (std::size_t i = 0; i < ds.images.size(); ++i) {
    const SatImage& im = ds.images[i];
    ImageReport& ir = r.images[i];
    Eigen::Vector2d c = Eigen::Vector2d::Zero();
    for (const auto& p : ir.footprint_lonlat) c += p / 4.0;
    try {
      const auto inc = im.rpc.IncidenceAt({c.x(), c.y(), ir.footprint_height_m});
      ir.incidence_zenith_deg = inc.zenith_deg;
      ir.incidence_azimuth_deg = inc.azimuth_deg;
      views.push_back(im.rpc.ViewVectorEnu({centre.x(), centre.y(), mid_alt}));
    } catch (const Error& e) {
      FailFile(im.metadata_path.string(), "{}", e.what());
    }
    if (im.acquisition_time) {
      const auto sun = geo::ComputeSolarPosition(*im.acquisition_time, c.x(), c.y(), ir.footprint_height_m);
      ir.sun_computed_azimuth_deg = sun.azimuth_deg;
      ir.sun_computed_elevation_deg = sun.elevation_deg;
    }
    geo::Box3 box;
    box.min = Eigen::Vector3d::Constant(INFINITY);
    box.max = Eigen::Vector3d::Constant(-INFINITY);
    for (const auto& p : ir.footprint_lonlat) {
      const Eigen::Vector3d t = frame.TileFromLonLatH({p.x(), p.y(), ir.footprint_height_m});
      box.min = box.min.cwiseMin(t);
      box.max = box.max.cwiseMax(t);
    }
    box.min.z() = ranges[i].min - frame.origin().z();
    box.max.z() = ranges[i].max - frame.origin().z();
    const geo::AffineFit fit = geo::FitAffineCamera(im.rpc, frame, box, im.width, im.height);
    ir.affine_rms_px = fit.rms_px;
    ir.affine_max_px = fit.max_px;
  }
  for (std::size_t a = 0; a < views.size(); ++a) {
    for (std::size_t b = a + 1; b < views.size(); ++b) {
      r.pairs.push_back({r.images[a].name, r.images[b].name, geo::IntersectionAngleDeg(views[a], views[b])});
    }
  }
  if (int(r.images.size()) < kMinImagesForStableReconstruction) {
    r.warnings.push_back(
        fmt::format("only {} image(s): the paper finds at least {} needed for a stable "
                    "reconstruction",
                    r.images.size(), kMinImagesForStableReconstruction));
  }
  for (const auto& ir : r.images) {
    if (!ir.acquisition_time) r.warnings.push_back(ir.name + ": no acquisition time in the metadata");
    if (!ir.sun_azimuth_deg || !ir.sun_elevation_deg) {
      r.warnings.push_back(ir.name + (ir.acquisition_time
                                          ? ": no sun angles in the metadata (computed from the time)"
                                          : ": no sun angles in the metadata and no time to compute "
                                            "them"));
    }
  }
  return r;
}

nlohmann::json ToJson(const DatasetReport& r) {
  using nlohmann::json;
  auto opt = [](const std::optional<double>& v) { return v ? json(*v) : json(nullptr); };
  json images = json::array();
  for (const auto& ir : r.images) {
    json fp = json::array();
    for (const auto& p : ir.footprint_lonlat) fp.push_back({p.x(), p.y()});
    images.push_back({{"name", ir.name},
                      {"width", ir.width},
                      {"height", ir.height},
                      {"acquisition_time", ir.acquisition_time ? json(*ir.acquisition_time) : json(nullptr)},
                      {"sun_azimuth_deg", opt(ir.sun_azimuth_deg)},
                      {"sun_elevation_deg", opt(ir.sun_elevation_deg)},
                      {"sun_computed_azimuth_deg", opt(ir.sun_computed_azimuth_deg)},
                      {"sun_computed_elevation_deg", opt(ir.sun_computed_elevation_deg)},
                      {"incidence_zenith_deg", ir.incidence_zenith_deg},
                      {"incidence_azimuth_deg", ir.incidence_azimuth_deg},
                      {"footprint_height_m", ir.footprint_height_m},
                      {"altitude_range_m", {ir.min_alt_m, ir.max_alt_m}},
                      {"altitude_source", ir.altitude_source},
                      {"footprint_lonlat", fp},
                      {"affine_rms_px", ir.affine_rms_px},
                      {"affine_max_px", ir.affine_max_px}});
  }
  json pairs = json::array();
  for (const auto& p : r.pairs) {
    pairs.push_back({{"a", p.a}, {"b", p.b}, {"intersection_angle_deg", p.intersection_angle_deg}});
  }
  return {{"root", r.root},
          {"layout", r.layout},
          {"aoi", r.aoi},
          {"utm_zone", r.utm_zone},
          {"centre_lonlat", {r.centre_lonlat.x(), r.centre_lonlat.y()}},
          {"images", images},
          {"pairs", pairs},
          {"warnings", r.warnings}};
}

std::string ToText(const DatasetReport& r) {
  auto opt = [](const std::optional<double>& v, int width) {
    return v ? fmt::format("{:>{}.2f}", *v, width) : fmt::format("{:>{}}", "-", width);
  };
  std::string s;
  s += fmt::format("dataset {} ({} layout), AOI {}, {} image(s), UTM zone {}, centre ({:.6f}, {:.6f})\n", r.root,
                   r.layout, r.aoi, r.images.size(), r.utm_zone, r.centre_lonlat.x(), r.centre_lonlat.y());
  s += fmt::format("{:<24} {:>11} {:<20} {:>7} {:>7} {:>7} {:>7} {:>7} {:>7} {:>8} {:>8}\n", "image", "size",
                   "acquired (UTC)", "sun_az", "sun_el", "calc_az", "calc_el", "view_zn", "view_az", "aff_rms",
                   "aff_max");
  for (const auto& ir : r.images) {
    s += fmt::format("{:<24} {:>11} {:<20} {} {} {} {} {:>7.2f} {:>7.2f} {:>8.4f} {:>8.4f}\n", ir.name,
                     fmt::format("{}x{}", ir.width, ir.height), ir.acquisition_time.value_or("-"),
                     opt(ir.sun_azimuth_deg, 7), opt(ir.sun_elevation_deg, 7), opt(ir.sun_computed_azimuth_deg, 7),
                     opt(ir.sun_computed_elevation_deg, 7), ir.incidence_zenith_deg, ir.incidence_azimuth_deg,
                     ir.affine_rms_px, ir.affine_max_px);
  }
  s += "angles in degrees (azimuth clockwise from north); affine residuals in pixels over the footprint and the "
       "altitude range\n";
  if (!r.pairs.empty()) {
    double lo = INFINITY, hi = 0;
    int in_range = 0;
    for (const auto& p : r.pairs) {
      lo = std::min(lo, p.intersection_angle_deg);
      hi = std::max(hi, p.intersection_angle_deg);
      in_range += p.intersection_angle_deg >= geo::kStereoMinIntersectionDeg &&
                  p.intersection_angle_deg <= geo::kStereoMaxIntersectionDeg;
    }
    s += fmt::format("{} pairs: intersection angles {:.2f} to {:.2f} deg, {} within the stereo range {}-{} deg\n",
                     r.pairs.size(), lo, hi, in_range, geo::kStereoMinIntersectionDeg,
                     geo::kStereoMaxIntersectionDeg);
    constexpr std::size_t kMaxPairsShown = 30;
    for (std::size_t i = 0; i < r.pairs.size() && i < kMaxPairsShown; ++i) {
      s +=
          fmt::format("  {:<24} {:<24} {:>7.2f}\n", r.pairs[i].a, r.pairs[i].b, r.pairs[i].intersection_angle_deg);
    }
    if (r.pairs.size() > kMaxPairsShown) {
      s += fmt::format("  ... {} more (all in --json)\n", r.pairs.size() - kMaxPairsShown);
    }
  }
  for (const auto& w : r.warnings) s += "warning: " + w + "\n";
  return s;
}

}  // namespace satsplat::io
