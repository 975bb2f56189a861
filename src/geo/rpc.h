#pragma once
// RPC00B rational polynomial camera model.
//
// Pixel convention (stated once for all of satsplat): image coordinates are continuous (col, row) with the
// centre of the first pixel at (0, 0), as in the RPC00B specification and rpcm. GDAL's RPC transformer uses
// the corner of the first pixel as (0, 0), so its pixel/line equal ours plus 0.5 (tested in rpc_test.cc).
// Geodetic coordinates are WGS84 longitude and latitude in degrees and ellipsoidal height in metres.

#include <Eigen/Core>

#include <array>
#include <map>
#include <string>

namespace satsplat::geo {

// One of the four 20-term cubic polynomials, coefficients in RPC00B term order:
// 1, L, P, H, LP, LH, PH, L^2, P^2, H^2, PLH, L^3, LP^2, LH^2, L^2P, P^3, PH^2, L^2H, P^2H, H^3
// with L = normalised longitude, P = normalised latitude, H = normalised height.
using RpcPolynomial = std::array<double, 20>;

struct RpcModel {
  double row_offset = 0, col_offset = 0, lat_offset = 0, lon_offset = 0, alt_offset = 0;
  double row_scale = 1, col_scale = 1, lat_scale = 1, lon_scale = 1, alt_scale = 1;
  RpcPolynomial row_num{}, row_den{}, col_num{}, col_den{};

  // (lon, lat, h) -> (col, row).
  Eigen::Vector2d Project(const Eigen::Vector3d& lon_lat_h) const;
  // Jacobian d(col, row) / d(lon, lat, h) in pixels per degree, degree, metre.
  Eigen::Matrix<double, 2, 3> ProjectJacobian(const Eigen::Vector3d& lon_lat_h) const;
  // (col, row, h) -> (lon, lat) by Newton iteration on the projection. Throws satsplat::Error when it does not
  // converge to kLocalizeTolerancePx within kLocalizeMaxIterations.
  Eigen::Vector2d Localize(const Eigen::Vector2d& col_row, double height) const;

  // View incidence at a ground point: zenith angle (0 = nadir view) and azimuth (clockwise from north) of the
  // direction from the ground point towards the satellite, in degrees.
  struct Incidence {
    double zenith_deg;
    double azimuth_deg;
  };
  Incidence IncidenceAt(const Eigen::Vector3d& lon_lat_h) const;
  // Unit vector from the ground point towards the satellite in the local east-north-up frame.
  Eigen::Vector3d ViewVectorEnu(const Eigen::Vector3d& lon_lat_h) const;

  // GDAL "RPC" metadata domain (LINE_OFF, SAMP_NUM_COEFF, ...). Missing or non-numeric keys throw Error naming
  // the key; the caller adds the file name.
  static RpcModel FromGdalMetadata(const std::map<std::string, std::string>& md);
  std::map<std::string, std::string> ToGdalMetadata() const;
};

// Intersection angle of a stereo pair at a ground point: the angle between the two directions towards the
// satellites (RpcModel::ViewVectorEnu of each view, unit vectors), degrees in [0, 180].
double IntersectionAngleDeg(const Eigen::Vector3d& view_a, const Eigen::Vector3d& view_b);

// The intersection angles that make a good stereo pair (paper, "Photogrammetric initialization": 5-30 deg, as
// ASP and s2p use): narrower pairs triangulate heights poorly, wider ones see too different surfaces to match.
inline constexpr double kStereoMinIntersectionDeg = 5.0;
inline constexpr double kStereoMaxIntersectionDeg = 30.0;

// Solver settings for RpcModel::Localize.
inline constexpr double kLocalizeTolerancePx = 1e-7;
inline constexpr int kLocalizeMaxIterations = 50;

}  // namespace satsplat::geo
