#pragma once
// Tie points between the images over one tile, the first step of the stereo initialisation (paper,
// "Photogrammetric initialization": the cameras are refined before stereo; docs/architecture.md, "Frames, units
// and conventions" for the pixel convention).
//
// Per image: the GDAL window around the projection of the tile's box (plus a margin; a whole image is never
// read), its band mean stretched to 8 bits between two percentiles of the window, OpenCV SIFT. Per image pair:
// each feature's search area predicted through the RPCs (the segment between its projections at the box's lowest
// and highest altitudes, widened by a margin), Lowe's ratio test within that area, mutual best matches, RANSAC
// on the affine fundamental matrix. Matches join into tracks by union-find; a track that holds two different
// features of one image is dropped; each track's observations are then refined to sub-pixel accuracy by
// correlation with its most nadir observation. Everything is deterministic: RANSAC draws from a seeded generator
// per pair.

#include <Eigen/Core>
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "geo/affine.h"
#include "io/dataset.h"
#include "io/raster.h"
#include "photogrammetry/pixel_window.h"

namespace satsplat::geo {
class TileFrame;
}

namespace satsplat::photogrammetry {

struct TiePointOptions {
  // Pixels added on every side of the box's projection when reading an image window; covers RPC biases of a few
  // pixels and SIFT's support region at the window's edge.
  double window_margin_px = 32;
  // A window larger than this many pixels is refused (memory; a tile of a few hundred metres at 0.3 m GSD is a
  // few million pixels).
  double max_window_pixels = 64e6;
  // The 8-bit stretch maps these percentiles of the window (band mean, nodata excluded) to 0 and 255 (s2p and
  // the issue: 0.5 / 99.5 %).
  double stretch_low_percent = 0.5;
  double stretch_high_percent = 99.5;
  // SIFT (OpenCV cv::SIFT::create): at most this many features per window (0 = all), and the contrast threshold:
  // half OpenCV's default 0.04 (Lowe 2004, section 4, uses 0.03), since a tile window is small and multi-date
  // views repeat few features; on the synthetic scenes 0.02 matches 53-66 of 66 pairs where 0.04 matched 25-58,
  // and lower values add no accuracy.
  int max_features = 8000;
  double sift_contrast_threshold = 0.02;
  // Lowe's ratio test: the best descriptor distance must be below this fraction of the second best (Lowe 2004,
  // section 7.1: 0.8 removes 90 % of the false matches and 5 % of the correct ones).
  double ratio = 0.8;
  // A candidate match must lie within this distance of the predicted search segment (RPC bias and tie point
  // error; s2p's epipolar pre-filter uses 10 px, `epipolar_thresh`).
  double search_margin_px = 10;
  // RANSAC on the affine fundamental matrix: inlier threshold on the distance to the epipolar line in both
  // images (sub-pixel: the affine camera fits the RPC over a tile to a few hundredths of a pixel,
  // docs/architecture.md), iterations at most, and the confidence of the adaptive stop (Hartley & Zisserman,
  // section 4.7.1).
  double ransac_threshold_px = 1.0;
  int ransac_max_iterations = 1000;
  double ransac_confidence = 0.999;
  // A pair with fewer RANSAC inliers contributes no matches: 4 points fit the affine F exactly, so a handful more
  // are needed before the consensus means anything.
  int min_pair_inliers = 10;
  // Sub-pixel refinement of every track: each observation is moved to the peak of the normalised cross-correlation
  // with the track's first observation, the reference patch warped by the local affine map between the two
  // images that the RPCs predict for a horizontal surface (area-based refinement of feature matches, as least-
  // squares matching, Gruen 1985). SIFT places the same blob a few tenths of a pixel apart in views of other
  // scale, rotation and illumination; correlation is good to a few hundredths. Patch radius in pixels (0 turns the
  // refinement off; 7: 15 x 15 px patches, the middle of the 11-21 px usual for area-based matching), the search
  // radius around the SIFT position (pixels, at least the SIFT error), and the lowest correlation kept (an
  // observation below it, or with its peak on the search border, leaves its track).
  int refine_patch_radius_px = 7;
  double refine_search_px = 1.5;
  double refine_min_ncc = 0.7;
  std::uint64_t seed = 1;

  void Check() const;
};

// One observation of a track: the image's index in the input list and its pixel in full-image coordinates (RPC
// convention: the centre of the first pixel is (0, 0)).
struct Observation {
  int image = 0;
  Eigen::Vector2d pixel = Eigen::Vector2d::Zero();
};

// A 3D point seen in several images (at most one observation per image, ordered by image index).
struct Track {
  std::vector<Observation> observations;
};

// The pixel window of an image read for a tile: [col0, col0 + width) x [row0, row0 + height).

struct PairStats {
  int image_a = 0, image_b = 0;
  int candidates = 0;        // mutual best matches that passed the ratio test inside the search area
  int inliers = 0;           // after RANSAC (0 when below min_pair_inliers)
  double inlier_rms_px = 0;  // epipolar distance RMS of the inliers
};

struct TiePointResult {
  std::vector<Track> tracks;
  std::vector<PixelWindow> windows;  // per image
  std::vector<int> features;         // SIFT features per image
  std::vector<int> observations;     // track observations per image
  std::vector<PairStats> pairs;      // every pair tried, (a, b) with a < b
  int dropped_tracks = 0;            // tracks with two features of one image
  int refined_observations = 0;      // moved by the sub-pixel refinement
  int rejected_observations = 0;     // left out by the refinement (low correlation, peak on the search border)
};

// The window of `image` that holds the projection of `box` (tile frame) with `margin_px` around it, clamped to
// the image. Throws Error naming the image when the projection misses the image.
PixelWindow TileWindow(const io::SatImage& image, const geo::TileFrame& frame, const geo::Box3& box,
                       double margin_px);

// The 8-bit stretch of a window: the mean of its bands, `low_percent` and `high_percent` of the valid values
// mapped to 0 and 255 (clamped). `valid` (same size, 0 or 255) marks the pixels that are not nodata. A constant
// window maps to 0.
struct Stretched {
  int width = 0, height = 0;
  std::vector<std::uint8_t> pixels, valid;
};
Stretched StretchTo8Bit(const io::Image& window, std::optional<double> nodata, double low_percent,
                        double high_percent);

// The affine fundamental matrix [[0, 0, a], [0, 0, b], [c, d, e]]: x_b^T F x_a = 0 for homogeneous pixels.
// Fitted by the gold-standard linear method (Hartley & Zisserman, algorithm 14.1): the correspondences are points
// (x_a, y_a, x_b, y_b) of R^4 and F is the hyperplane through them, the singular vector of the smallest singular
// value of their centred matrix. Needs at least 4 correspondences; throws Error when they are degenerate.
Eigen::Matrix3d FitAffineFundamental(const std::vector<Eigen::Vector2d>& pa,
                                     const std::vector<Eigen::Vector2d>& pb);
// The larger of the distances of x_b to the epipolar line F x_a and of x_a to the line F^T x_b, pixels.
double AffineEpipolarDistance(const Eigen::Matrix3d& F, const Eigen::Vector2d& xa, const Eigen::Vector2d& xb);

// Tie points between `images` over `box` (tile frame `frame`). Throws Error when fewer than 2 images are given,
// when an image does not see the box, or when no tie point is found ("tile <name>: no tie points ..." naming
// the images and their feature counts). `tile_name` only names the tile in messages.
TiePointResult FindTiePoints(const std::vector<io::SatImage>& images, const geo::TileFrame& frame,
                             const geo::Box3& box, const TiePointOptions& options,
                             const std::string& tile_name = "");

}  // namespace satsplat::photogrammetry
