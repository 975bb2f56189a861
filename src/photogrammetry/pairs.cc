#include "photogrammetry/pairs.h"

#include <fmt/format.h>
#include <fmt/ranges.h>

#include <algorithm>
#include <cmath>

#include "geo/frame.h"
#include "geo/sun.h"
#include "util/error.h"
#include "util/options.h"

namespace satsplat::photogrammetry {
namespace {

constexpr double kDaysPerYear = 365.2425;  // Gregorian mean year

// Angles listed in the no-pair error before "... and N more".
constexpr std::size_t kMaxAnglesInError = 20;

struct SunInfo {
  Eigen::Vector3d direction;
  bool computed = false;
};

std::optional<SunInfo> SunOf(const io::SatImage& im, const Eigen::Vector3d& llh) {
  if (im.sun_azimuth_deg && im.sun_elevation_deg) {
    return SunInfo{geo::SunDirection(*im.sun_azimuth_deg, *im.sun_elevation_deg), false};
  }
  if (im.acquisition_time) {
    const geo::SolarPosition s = geo::ComputeSolarPosition(*im.acquisition_time, llh.x(), llh.y(), llh.z());
    return SunInfo{geo::SunDirection(s.azimuth_deg, s.elevation_deg), true};
  }
  return std::nullopt;
}

}  // namespace

void PairSelectionOptions::Check() const {
  SATSPLAT_CHECK_OPTION_RANGE(min_intersection_deg, 0.0, 180.0);
  SATSPLAT_CHECK_OPTION_RANGE(max_intersection_deg, 0.0, 180.0);
  SATSPLAT_CHECK_OPTIONS_AGREE(min_intersection_deg < max_intersection_deg, min_intersection_deg,
                               fmt::format("must be below max_intersection_deg ({})", max_intersection_deg));
  SATSPLAT_CHECK_OPTION_GE(max_pairs, 1);
  SATSPLAT_CHECK_OPTION(std::isfinite(date_gap_scale_days) && date_gap_scale_days > 0, date_gap_scale_days,
                        "must be finite and > 0");
  SATSPLAT_CHECK_OPTION(std::isfinite(sun_difference_scale_deg) && sun_difference_scale_deg > 0,
                        sun_difference_scale_deg, "must be finite and > 0");
}

double DayOfYear(const UtcTime& t) {
  UtcTime jan1;
  jan1.year = t.year;
  return (t.PosixSeconds() - jan1.PosixSeconds()) / 86400.0;
}

double DayOfYearDistance(const UtcTime& a, const UtcTime& b) {
  const double d = std::fmod(std::abs(DayOfYear(a) - DayOfYear(b)), kDaysPerYear);
  return std::min(d, kDaysPerYear - d);
}

std::vector<StereoPair> SelectPairs(const std::vector<io::SatImage>& images, const geo::TileFrame& frame,
                                    const geo::Box3& box, const PairSelectionOptions& options) {
  options.Check();
  const Eigen::Vector3d centre = 0.5 * (box.min + box.max);
  const Eigen::Vector3d llh = frame.LonLatHFromTile(centre);

  struct View {
    int index;
    Eigen::Vector3d towards_satellite;
    std::optional<SunInfo> sun;
  };
  std::vector<View> views;
  std::vector<std::string> unseen;
  for (std::size_t i = 0; i < images.size(); ++i) {
    const io::SatImage& im = images[i];
    const Eigen::Vector2d px = im.rpc.Project(llh);
    if (im.width > 0 && im.height > 0 &&
        !(px.x() >= -0.5 && px.x() <= im.width - 0.5 && px.y() >= -0.5 && px.y() <= im.height - 0.5)) {
      unseen.push_back(im.name);
      continue;
    }
    try {
      views.push_back({int(i), im.rpc.ViewVectorEnu(llh), SunOf(im, llh)});
    } catch (const Error& e) {
      Fail("{}: no view direction at the tile centre: {}", im.name, e.what());
    }
  }
  if (views.size() < 2) {
    Fail("stereo needs at least 2 images over the tile centre (lon {:.6f}, lat {:.6f}), found {} of {}{}", llh.x(),
         llh.y(), views.size(), images.size(),
         unseen.empty() ? std::string() : fmt::format(" (not seeing it: {})", fmt::join(unseen, ", ")));
  }

  std::vector<StereoPair> pairs;
  std::vector<std::string> rejected;
  const double mid = 0.5 * (options.min_intersection_deg + options.max_intersection_deg);
  for (std::size_t i = 0; i < views.size(); ++i) {
    for (std::size_t j = i + 1; j < views.size(); ++j) {
      const io::SatImage& ia = images[views[i].index];
      const io::SatImage& ib = images[views[j].index];
      StereoPair p;
      p.a = views[i].index;
      p.b = views[j].index;
      p.name_a = ia.name;
      p.name_b = ib.name;
      p.intersection_angle_deg = geo::IntersectionAngleDeg(views[i].towards_satellite, views[j].towards_satellite);
      if (p.intersection_angle_deg < options.min_intersection_deg ||
          p.intersection_angle_deg > options.max_intersection_deg) {
        rejected.push_back(fmt::format("{}-{} {:.2f}", p.name_a, p.name_b, p.intersection_angle_deg));
        continue;
      }
      if (ia.acquisition_time && ib.acquisition_time) {
        p.date_gap_days = DayOfYearDistance(*ia.acquisition_time, *ib.acquisition_time);
        p.cost += *p.date_gap_days / options.date_gap_scale_days;
      } else {
        ++p.missing_terms;
        for (const io::SatImage* im : {&ia, &ib}) {
          if (!im->acquisition_time) p.notes.push_back(im->name + ": no acquisition time, date gap unknown");
        }
      }
      const auto& sa = views[i].sun;
      const auto& sb = views[j].sun;
      if (sa && sb) {
        p.sun_difference_deg = geo::IntersectionAngleDeg(sa->direction, sb->direction);
        p.cost += *p.sun_difference_deg / options.sun_difference_scale_deg;
        for (const auto& [im, s] : {std::pair{&ia, sa}, std::pair{&ib, sb}}) {
          if (s->computed) p.notes.push_back(im->name + ": no sun angles in the metadata, computed from the time");
        }
      } else {
        ++p.missing_terms;
        for (const auto& [im, s] : {std::pair{&ia, sa}, std::pair{&ib, sb}}) {
          if (!s) p.notes.push_back(im->name + ": no sun angles and no time, sun difference unknown");
        }
      }
      if (p.missing_terms > 0) p.notes.push_back("ranked after the pairs whose date gap and sun are known");
      pairs.push_back(std::move(p));
    }
  }
  if (pairs.empty()) {
    std::string listed = fmt::format(
        "{}", fmt::join(rejected.begin(), rejected.begin() + std::min(rejected.size(), kMaxAnglesInError), ", "));
    if (rejected.size() > kMaxAnglesInError)
      listed += fmt::format(" and {} more", rejected.size() - kMaxAnglesInError);
    Fail("no image pair has an intersection angle within [{}, {}] deg over the tile; angles found (deg): {}",
         options.min_intersection_deg, options.max_intersection_deg, listed);
  }
  std::stable_sort(pairs.begin(), pairs.end(), [mid](const StereoPair& x, const StereoPair& y) {
    if (x.missing_terms != y.missing_terms) return x.missing_terms < y.missing_terms;
    if (x.cost != y.cost) return x.cost < y.cost;
    return std::abs(x.intersection_angle_deg - mid) < std::abs(y.intersection_angle_deg - mid);
  });
  if (int(pairs.size()) > options.max_pairs) pairs.resize(options.max_pairs);
  return pairs;
}

}  // namespace satsplat::photogrammetry
