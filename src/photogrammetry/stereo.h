#pragma once
// The stereo DSM of a tile from its images alone (paper, "Photogrammetric initialization"; docs/architecture.md,
// "Modules and layering"): tie points, RPC bias adjustment, pair selection, for each pair rectification (split
// where the affine residual needs it), semi-global matching and triangulation, then the fusion of every pair's
// points on the DSM grid. Each step is its own module; this file only chains them.

#include <string>
#include <utility>
#include <vector>

#include "geo/affine.h"
#include "geo/frame.h"
#include "io/dataset.h"
#include "photogrammetry/bias_adjustment.h"
#include "photogrammetry/fusion.h"
#include "photogrammetry/matcher.h"
#include "photogrammetry/pairs.h"
#include "photogrammetry/rectify.h"
#include "photogrammetry/tie_points.h"
#include "photogrammetry/triangulate.h"

namespace satsplat::photogrammetry {

struct StereoOptions {
  TiePointOptions tie_points;
  // Corrects each image's RPC by the adjustment's translation before the pairs are rectified.
  bool adjust_biases = true;
  BiasAdjustmentOptions bias;
  PairSelectionOptions pairs;
  RectificationOptions rectification;
  SgbmOptions matcher;
  TriangulationOptions triangulation;
  FusionOptions fusion;
  void Check() const;
};

struct StereoPairReport {
  std::string left, right;
  double intersection_angle_deg = 0;
  int pieces = 0;             // rectified pieces of the box
  double valid_fraction = 0;  // of the rectified pixels with a disparity, over the pieces
  std::int64_t points = 0;    // triangulated points kept
  std::int64_t rejected = 0;  // triangulated points rejected (epipolar error, altitude bounds)
  double seconds = 0;         // rectification, matching and triangulation of the pair
};

struct StereoResult {
  FusedDsm dsm;
  BiasAdjustmentReport bias;
  TiePointResult tie_points;
  std::vector<StereoPairReport> pairs;
  // Wall time of each step in order: tie_points, bias_adjustment, pairs (selection, rectification, matching,
  // triangulation of every pair), fusion.
  std::vector<std::pair<std::string, double>> step_seconds;
};

// Throws satsplat::Error (naming the images or the tile) when fewer than 2 images see the box, no tie points
// are found, no pair is within the angle range, or the matcher's memory budget is exceeded.
StereoResult RunStereo(const std::vector<io::SatImage>& images, const geo::TileFrame& frame, const geo::Box3& box,
                       const StereoOptions& options = {});

// The image's RPC with a translation correction folded into its offsets: corrected pixel = RPC pixel + t.
geo::RpcModel CorrectedRpc(const geo::RpcModel& rpc, const ImageCorrection& correction);

}  // namespace satsplat::photogrammetry
