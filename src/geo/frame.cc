#include "geo/frame.h"

#include <proj.h>

#include <cmath>

#include "util/error.h"

namespace satsplat::geo {

std::string UtmZone::Name() const { return fmt::format("{}{}", zone, north ? 'N' : 'S'); }

std::optional<UtmZone> UtmZoneOfEpsg(int epsg) {
  if ((epsg > 32600 && epsg <= 32660) || (epsg > 32700 && epsg <= 32760)) return UtmZone{epsg % 100, epsg < 32700};
  return std::nullopt;
}

UtmZone UtmZoneOf(double lon_deg, double lat_deg) {
  SATSPLAT_CHECK(std::isfinite(lon_deg) && std::isfinite(lat_deg) && lat_deg >= -80.0 && lat_deg <= 84.0,
                 "UTM is defined for latitudes in [-80, 84], got ({}, {})", lon_deg, lat_deg);
  double lon = std::fmod(lon_deg + 180.0, 360.0);
  if (lon < 0) lon += 360.0;
  int zone = static_cast<int>(std::floor(lon / 6.0)) + 1;
  if (zone > 60) zone = 60;
  // Southwest Norway: zone 32 widened to 3-12 E between 56 and 64 N.
  if (lat_deg >= 56.0 && lat_deg < 64.0 && lon_deg >= 3.0 && lon_deg < 12.0) zone = 32;
  // Svalbard: zones 31, 33, 35, 37 between 72 and 84 N.
  if (lat_deg >= 72.0) {
    if (lon_deg >= 0.0 && lon_deg < 9.0)
      zone = 31;
    else if (lon_deg >= 9.0 && lon_deg < 21.0)
      zone = 33;
    else if (lon_deg >= 21.0 && lon_deg < 33.0)
      zone = 35;
    else if (lon_deg >= 33.0 && lon_deg < 42.0)
      zone = 37;
  }
  return {zone, lat_deg >= 0.0};
}

struct UtmProjection::Impl {
  PJ_CONTEXT* ctx = nullptr;
  PJ* pj = nullptr;
  ~Impl() {
    if (pj) proj_destroy(pj);
    if (ctx) proj_context_destroy(ctx);
  }
};

UtmProjection::UtmProjection(UtmZone zone) : zone_(zone), impl_(std::make_unique<Impl>()) {
  SATSPLAT_CHECK(zone.zone >= 1 && zone.zone <= 60, "invalid UTM zone {}", zone.zone);
  impl_->ctx = proj_context_create();
  const std::string dst = fmt::format("EPSG:{}", zone.Epsg());
  PJ* raw = proj_create_crs_to_crs(impl_->ctx, "EPSG:4326", dst.c_str(), nullptr);
  if (!raw) Fail("PROJ cannot create the transformation EPSG:4326 -> {}", dst);
  impl_->pj = proj_normalize_for_visualization(impl_->ctx, raw);  // lon, lat axis order
  proj_destroy(raw);
  if (!impl_->pj) Fail("PROJ cannot normalise the axis order of EPSG:4326 -> {}", dst);
}

UtmProjection::~UtmProjection() = default;
UtmProjection::UtmProjection(UtmProjection&&) noexcept = default;
UtmProjection& UtmProjection::operator=(UtmProjection&&) noexcept = default;

Eigen::Vector2d UtmProjection::Forward(const Eigen::Vector2d& lon_lat) const {
  const PJ_COORD out = proj_trans(impl_->pj, PJ_FWD, proj_coord(lon_lat.x(), lon_lat.y(), 0, 0));
  if (!std::isfinite(out.xy.x) || !std::isfinite(out.xy.y)) {
    Fail("PROJ cannot project ({}, {}) to UTM {}", lon_lat.x(), lon_lat.y(), zone_.Name());
  }
  return {out.xy.x, out.xy.y};
}

Eigen::Vector2d UtmProjection::Inverse(const Eigen::Vector2d& en) const {
  const PJ_COORD out = proj_trans(impl_->pj, PJ_INV, proj_coord(en.x(), en.y(), 0, 0));
  if (!std::isfinite(out.lp.lam) || !std::isfinite(out.lp.phi)) {
    Fail("PROJ cannot unproject ({}, {}) from UTM {}", en.x(), en.y(), zone_.Name());
  }
  return {out.lp.lam, out.lp.phi};
}

TileFrame::TileFrame(UtmZone zone, const Eigen::Vector3d& origin_utm_h) : proj_(zone), origin_(origin_utm_h) {}

TileFrame TileFrame::AtLonLat(double lon_deg, double lat_deg, double h0) {
  const UtmZone zone = UtmZoneOf(lon_deg, lat_deg);
  UtmProjection p(zone);
  const Eigen::Vector2d en = p.Forward({lon_deg, lat_deg});
  return TileFrame(zone, {en.x(), en.y(), h0});
}

Eigen::Vector3d TileFrame::TileFromLonLatH(const Eigen::Vector3d& llh) const {
  const Eigen::Vector2d en = proj_.Forward(llh.head<2>());
  return Eigen::Vector3d(en.x(), en.y(), llh.z()) - origin_;
}

Eigen::Vector3d TileFrame::LonLatHFromTile(const Eigen::Vector3d& p) const {
  const Eigen::Vector3d u = p + origin_;
  const Eigen::Vector2d ll = proj_.Inverse(u.head<2>());
  return {ll.x(), ll.y(), u.z()};
}

double TileFrame::MeridianConvergenceDeg(double lon_deg, double lat_deg) const {
  // True north on the grid: the image of a short step north along the meridian.
  constexpr double kStepDeg = 1e-4;
  const Eigen::Vector2d a = proj_.Forward({lon_deg, lat_deg - kStepDeg});
  const Eigen::Vector2d b = proj_.Forward({lon_deg, lat_deg + kStepDeg});
  const Eigen::Vector2d d = b - a;
  return std::atan2(d.x(), d.y()) * 180.0 / M_PI;
}

}  // namespace satsplat::geo
