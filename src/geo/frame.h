#pragma once
// The tile frame: metric, right-handed, x = easting - E0, y = northing - N0, z = ellipsoidal height - h0 (metres),
// in the UTM zone of the area's centre (EPSG 326zz north, 327zz south). Conversions go through PROJ.

#include <Eigen/Core>
#include <memory>
#include <optional>
#include <string>

namespace satsplat::geo {

struct UtmZone {
  int zone = 0;       // 1..60
  bool north = true;  // northern hemisphere (EPSG 326zz) or southern (327zz)
  int Epsg() const { return (north ? 32600 : 32700) + zone; }
  std::string Name() const;  // e.g. "17N"
};

// The UTM zone of a point, with the Norway (32V) and Svalbard (31X-37X) exceptions. Latitude 0 is north.
UtmZone UtmZoneOf(double lon_deg, double lat_deg);
// The zone of a UTM EPSG code (326zz north, 327zz south, zz in 1..60); nullopt for any other code.
std::optional<UtmZone> UtmZoneOfEpsg(int epsg);

// WGS84 lon/lat <-> UTM easting/northing through PROJ (one transformation object; not thread-safe: use one
// per thread).
class UtmProjection {
 public:
  explicit UtmProjection(UtmZone zone);
  ~UtmProjection();
  UtmProjection(UtmProjection&&) noexcept;
  UtmProjection& operator=(UtmProjection&&) noexcept;

  const UtmZone& zone() const { return zone_; }
  Eigen::Vector2d Forward(const Eigen::Vector2d& lon_lat) const;     // -> (easting, northing)
  Eigen::Vector2d Inverse(const Eigen::Vector2d& east_north) const;  // -> (lon, lat)

 private:
  struct Impl;
  UtmZone zone_;
  std::unique_ptr<Impl> impl_;
};

class TileFrame {
 public:
  // Frame with origin (E0, N0, h0) in `zone`.
  TileFrame(UtmZone zone, const Eigen::Vector3d& origin_utm_h);
  // Frame in the zone of (lon, lat) with its origin at that point and height h0.
  static TileFrame AtLonLat(double lon_deg, double lat_deg, double h0);

  const UtmZone& zone() const { return proj_.zone(); }
  const Eigen::Vector3d& origin() const { return origin_; }  // (E0, N0, h0)

  Eigen::Vector3d TileFromLonLatH(const Eigen::Vector3d& lon_lat_h) const;
  Eigen::Vector3d LonLatHFromTile(const Eigen::Vector3d& p_tile) const;
  Eigen::Vector3d TileFromUtm(const Eigen::Vector3d& east_north_h) const { return east_north_h - origin_; }
  Eigen::Vector3d UtmFromTile(const Eigen::Vector3d& p_tile) const { return p_tile + origin_; }

  // Angle from grid north to true north at a point (meridian convergence), degrees, positive when true north
  // lies clockwise (east) of grid north. An azimuth from true north a becomes a - convergence on the grid.
  double MeridianConvergenceDeg(double lon_deg, double lat_deg) const;

 private:
  UtmProjection proj_;
  Eigen::Vector3d origin_;
};

}  // namespace satsplat::geo
