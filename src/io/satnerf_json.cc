#include "io/satnerf_json.h"

#include <fmt/format.h>

#include <cmath>
#include <nlohmann/json.hpp>

#include "util/atomic_file.h"
#include "util/error.h"

namespace satsplat::io {
namespace fs = std::filesystem;
using nlohmann::json;

namespace {

// The largest image side (pixels) a Sat-NeRF JSON may declare: 2^20, far above today's deliveries (a WorldView
// or Pleiades strip is about 60,000 pixels wide); a larger one is refused as implausible, naming the file.
constexpr double kMaxImageSidePx = 1 << 20;

// A number given as a JSON number or as a numeric string ("+50.8").
std::optional<double> AsNumber(const json& v) {
  if (v.is_number()) return v.get<double>();
  if (v.is_string()) {
    const std::string s = v.get<std::string>();
    char* end = nullptr;
    const double d = std::strtod(s.c_str(), &end);
    if (end != s.c_str() && *end == '\0' && std::isfinite(d)) return d;
  }
  return std::nullopt;
}

// `prefix` names the enclosing object in messages ("rpc.").
double RequireNumber(const json& j, const char* key, const char* prefix = "") {
  if (!j.contains(key)) Fail("missing field '{}{}'", prefix, key);
  const auto v = AsNumber(j.at(key));
  if (!v) Fail("field '{}{}' is not a number: {}", prefix, key, j.at(key).dump());
  return *v;
}

std::optional<double> OptionalNumber(const json& j, const char* key) {
  if (!j.contains(key) || j.at(key).is_null()) return std::nullopt;
  const auto v = AsNumber(j.at(key));
  if (!v) Fail("field '{}' is not a number: {}", key, j.at(key).dump());
  return v;
}

geo::RpcPolynomial RequireCoeffs(const json& j, const char* key) {
  if (!j.contains(key)) Fail("missing field 'rpc.{}'", key);
  const json& a = j.at(key);
  if (!a.is_array() || a.size() != 20) Fail("field 'rpc.{}' must be an array of 20 numbers", key);
  geo::RpcPolynomial c{};
  for (std::size_t i = 0; i < 20; ++i) {
    const auto v = AsNumber(a[i]);
    if (!v) Fail("field 'rpc.{}[{}]' is not a number: {}", key, i, a[i].dump());
    c[i] = *v;
  }
  return c;
}

}  // namespace

geo::RpcModel RpcFromJson(const json& j) {
  if (!j.is_object()) Fail("field 'rpc' must be an object");
  auto num = [&](const char* key) { return RequireNumber(j, key, "rpc."); };
  geo::RpcModel m;
  m.row_offset = num("row_offset");
  m.col_offset = num("col_offset");
  m.lat_offset = num("lat_offset");
  m.lon_offset = num("lon_offset");
  m.alt_offset = num("alt_offset");
  m.row_scale = num("row_scale");
  m.col_scale = num("col_scale");
  m.lat_scale = num("lat_scale");
  m.lon_scale = num("lon_scale");
  m.alt_scale = num("alt_scale");
  m.row_num = RequireCoeffs(j, "row_num");
  m.row_den = RequireCoeffs(j, "row_den");
  m.col_num = RequireCoeffs(j, "col_num");
  m.col_den = RequireCoeffs(j, "col_den");
  for (double s : {m.row_scale, m.col_scale, m.lat_scale, m.lon_scale, m.alt_scale}) {
    if (s == 0) Fail("RPC has a zero scale");
  }
  return m;
}

json RpcToJson(const geo::RpcModel& m) {
  return {{"row_offset", m.row_offset}, {"col_offset", m.col_offset}, {"lat_offset", m.lat_offset},
          {"lon_offset", m.lon_offset}, {"alt_offset", m.alt_offset}, {"row_scale", m.row_scale},
          {"col_scale", m.col_scale},   {"lat_scale", m.lat_scale},   {"lon_scale", m.lon_scale},
          {"alt_scale", m.alt_scale},   {"row_num", m.row_num},       {"row_den", m.row_den},
          {"col_num", m.col_num},       {"col_den", m.col_den}};
}

SatImage ReadSatNerfJson(const fs::path& path) {
  const std::string text = ReadTextFile(path);
  json j;
  try {
    j = json::parse(text);
  } catch (const json::exception& e) {
    FailFile(path.string(), "invalid JSON: {}", e.what());
  }
  try {
    if (!j.is_object()) Fail("top level must be an object");
    SatImage img;
    img.metadata_path = path;
    img.name = path.stem().string();
    if (!j.contains("rpc")) Fail("missing field 'rpc'");
    img.rpc = RpcFromJson(j.at("rpc"));
    for (const char* key : {"width", "height"}) {
      const double v = RequireNumber(j, key);
      if (!(v > 0) || v != std::floor(v))
        Fail("field '{}' must be a positive whole number of pixels, got {}", key, v);
      if (v > kMaxImageSidePx) {
        Fail("field '{}' of {} pixels is implausibly large (at most {} accepted)", key, v, kMaxImageSidePx);
      }
    }
    img.width = static_cast<int>(RequireNumber(j, "width"));
    img.height = static_cast<int>(RequireNumber(j, "height"));
    img.sun_elevation_deg = OptionalNumber(j, "sun_elevation");
    img.sun_azimuth_deg = OptionalNumber(j, "sun_azimuth");
    img.min_alt_m = OptionalNumber(j, "min_alt");
    img.max_alt_m = OptionalNumber(j, "max_alt");
    if (img.min_alt_m && img.max_alt_m && *img.min_alt_m > *img.max_alt_m) Fail("min_alt is above max_alt");
    if (j.contains("acquisition_date") && !j.at("acquisition_date").is_null()) {
      const json& d = j.at("acquisition_date");
      const std::string s = d.is_string() ? d.get<std::string>() : d.dump();
      img.acquisition_time = ParseUtcTime(s);
      if (!img.acquisition_time) Fail("field 'acquisition_date' is not a date (YYYYMMDDhhmmss): {}", d.dump());
    }
    if (j.contains("geojson")) {
      const json& g = j.at("geojson");
      if (!g.contains("coordinates") || !g.at("coordinates").is_array() || g.at("coordinates").empty()) {
        Fail("field 'geojson.coordinates' must hold a polygon");
      }
      for (const json& c : g.at("coordinates")[0]) {
        if (!c.is_array() || c.size() < 2 || !c[0].is_number() || !c[1].is_number()) {
          Fail("field 'geojson.coordinates' holds a point that is not [lon, lat]");
        }
        img.footprint_lonlat.emplace_back(c[0].get<double>(), c[1].get<double>());
      }
    }
    if (j.contains("img") && j.at("img").is_string()) {
      const fs::path image = path.parent_path() / j.at("img").get<std::string>();
      std::error_code ec;
      if (fs::is_regular_file(image, ec)) img.image_path = image;
      img.name = fs::path(j.at("img").get<std::string>()).stem().string();
    }
    return img;
  } catch (const FileError&) {
    throw;
  } catch (const Error& e) {
    FailFile(path.string(), "{}", e.what());
  } catch (const json::exception& e) {
    FailFile(path.string(), "unexpected JSON content: {}", e.what());
  }
}

void WriteSatNerfJson(const fs::path& path, const SatImage& img) {
  json j;
  // `img` as given: a bare file name (beside the JSON) or a path relative to the JSON's folder.
  j["img"] = img.image_path.empty() ? img.name + ".tif" : img.image_path.generic_string();
  j["width"] = img.width;
  j["height"] = img.height;
  if (img.sun_elevation_deg) j["sun_elevation"] = fmt::format("{:+.6f}", *img.sun_elevation_deg);
  if (img.sun_azimuth_deg) j["sun_azimuth"] = fmt::format("{:.6f}", *img.sun_azimuth_deg);
  if (img.acquisition_time) {
    const UtcTime& t = *img.acquisition_time;
    j["acquisition_date"] = fmt::format("{:04d}{:02d}{:02d}{:02d}{:02d}{:02d}", t.year, t.month, t.day, t.hour,
                                        t.minute, int(t.second));
  }
  if (!img.footprint_lonlat.empty()) {
    json ring = json::array();
    Eigen::Vector2d c = Eigen::Vector2d::Zero();
    for (const auto& p : img.footprint_lonlat) {
      ring.push_back({p.x(), p.y()});
      c += p;
    }
    c /= double(img.footprint_lonlat.size());
    j["geojson"] = {{"type", "Polygon"}, {"coordinates", json::array({ring})}, {"center", {c.x(), c.y()}}};
  }
  if (img.min_alt_m) j["min_alt"] = *img.min_alt_m;
  if (img.max_alt_m) j["max_alt"] = *img.max_alt_m;
  j["rpc"] = RpcToJson(img.rpc);
  WriteTextAtomically(path, j.dump(2) + "\n");
}

}  // namespace satsplat::io
