#pragma once
// Stereo pair selection over a tile (paper, "Photogrammetric initialization"; issue 13): the pairs of images
// whose intersection angle at the tile centre lies in a range (5-30 deg by default), ranked so that the pairs
// most alike in season and sun come first, since they match best (Facciolo et al. 2017, "Automatic 3D
// reconstruction from multi-date satellite images": pairs close in date give the best DSMs).

#include <optional>
#include <string>
#include <vector>

#include "geo/affine.h"
#include "geo/rpc.h"
#include "io/dataset.h"

namespace satsplat::geo {
class TileFrame;
}

namespace satsplat::photogrammetry {

// A date gap of this many days (day-of-year distance) weighs as much in the ranking as
// kSunDifferenceScaleDeg of sun difference: a month of season shifts the sun elevation at mid latitudes by about
// 10 deg near the equinoxes, so the two scales measure the same change of illumination.
inline constexpr double kDateGapScaleDays = 30.0;
inline constexpr double kSunDifferenceScaleDeg = 10.0;
// The default number of pairs kept per tile (issue 13, `stereo.max_pairs`).
inline constexpr int kDefaultMaxPairs = 10;

struct PairSelectionOptions {
  double min_intersection_deg = geo::kStereoMinIntersectionDeg;
  double max_intersection_deg = geo::kStereoMaxIntersectionDeg;
  int max_pairs = kDefaultMaxPairs;
  double date_gap_scale_days = kDateGapScaleDays;
  double sun_difference_scale_deg = kSunDifferenceScaleDeg;

  void Check() const;
};

struct StereoPair {
  int a = 0, b = 0;  // indices into the images given to SelectPairs, a < b
  std::string name_a, name_b;
  double intersection_angle_deg = 0;
  // Day-of-year distance in [0, 183] (the same season in different years is a gap of 0); absent without both
  // acquisition times.
  std::optional<double> date_gap_days;
  // Angle between the two sun directions, from the metadata angles or, where they are missing, computed from
  // the acquisition time; absent when one image has neither.
  std::optional<double> sun_difference_deg;
  // Ranking cost: date_gap_days / date_gap_scale_days + sun_difference_deg / sun_difference_scale_deg over the
  // terms that are known. Pairs that miss a term rank after all pairs that have it (see SelectPairs).
  double cost = 0;
  int missing_terms = 0;           // 0, 1 or 2 of (date gap, sun difference)
  std::vector<std::string> notes;  // why a term is missing or where the sun came from
};

// Pairs of `images` whose intersection angle at the centre of `box` (tile frame `frame`) lies within
// [min_intersection_deg, max_intersection_deg], best first: by missing_terms, then by cost, then by intersection
// angle nearest the middle of the range; at most max_pairs. Images whose pixel of the box centre lies outside
// their image (when their size is known) do not see the tile and are left out. Throws satsplat::Error when
// fewer than 2 images see the tile, or when no pair is within the range; that message lists the angles found.
std::vector<StereoPair> SelectPairs(const std::vector<io::SatImage>& images, const geo::TileFrame& frame,
                                    const geo::Box3& box, const PairSelectionOptions& options = {});

// Day of year of a UTC time, 0-based and fractional (1 January 00:00 is 0).
double DayOfYear(const UtcTime& t);
// Day-of-year distance of two times on a 365.2425-day circle, in [0, 182.62].
double DayOfYearDistance(const UtcTime& a, const UtcTime& b);

}  // namespace satsplat::photogrammetry
