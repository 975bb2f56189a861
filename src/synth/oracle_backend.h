#pragma once
// The `oracle` worker backend (`satsplat worker --backend oracle --model SCENE_DIR`, test-only): answers a refine
// request with the synthetic scene's true view for the request's pseudo view (its camera and sun, the request's
// "view" field; docs/formats.md, "The worker protocol"), so a refine stage fed by it is fed the best targets
// there are, which proves that the loop turns good targets into a better model. The true view (synth/
// truth_view.h: the true surface, no cars, no noise, the view's sun) is matched to the render's colour space by a
// per-channel affine map (FitRenderColours), since the render's radiometry is the model's reference colour space,
// not the truth's.

#include <memory>

#include "synth/truth_view.h"
#include "worker/backends.h"

namespace satsplat::synth {

// Fewer covered pixels than this leave the colour fit at the identity (a = 1, c = 0).
inline constexpr int kOracleMinFitPixels = 16;
// The colour fit compares means of blocks of this many pixels a side (low frequencies, which the render's blur
// and a small misregistration leave alike in both images), over the blocks at least half covered.
inline constexpr int kOracleFitBlockPx = 8;
// With fewer such blocks than this (a small or mostly empty view) the fit compares pixels instead.
inline constexpr int kOracleMinFitBlocks = 16;

// The per-channel map render ~ gain truth + offset.
struct ColourMap {
  double gain[3] = {1, 1, 1};
  double offset[3] = {0, 0, 0};
};

// The map from the truth's colours (`truth`, 3 bands) to the render's (`render`, 3 bands, or 4 with alpha: pixels
// with alpha below worker::kHoleAlpha and non-finite values are left out), per channel: the gain is the ratio of
// the two block-mean standard deviations, signed by their covariance (the reduced major axis), the offset matches
// the means. Not the least-squares gain cov / var(truth): where the render lacks the truth's detail or is off
// by a pixel, their correlation is below 1 and the least-squares gain shrinks by it, so the oracle handed out
// targets with 40-60 % of the truth's local contrast (docs/benchmarks.md, "The refine stage"). The identity
// where fewer than kOracleMinFitPixels pixels are covered or the truth is flat.
ColourMap FitRenderColours(const io::Image& render, const splat::Image<float>& truth);

class OracleBackend : public worker::Backend {
 public:
  // `options.model_dir`: the synthetic dataset's folder (its synth_truth.json). FileError naming it otherwise.
  explicit OracleBackend(const worker::BackendOptions& options);
  std::string name() const override { return "oracle"; }
  std::vector<worker::Op> capabilities() const override { return {worker::Op::kRefine}; }
  // Error naming what is missing when the request has no view, its frame is in another UTM zone, or the camera
  // is malformed.
  io::Image Refine(const io::Image& input, const worker::Request& request) override;

 private:
  TruthScene truth_;
};

// Adds `oracle` to a registry of worker backends.
void AddOracleBackend(worker::BackendRegistry* registry);

}  // namespace satsplat::synth
