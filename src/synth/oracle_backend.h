#pragma once
// The `oracle` worker backend (`satsplat worker --backend oracle --model SCENE_DIR`, test-only): answers a refine
// request with the synthetic scene's true view for the request's pseudo view (its camera and sun, the request's
// "view" field; docs/formats.md, "The worker protocol"), so a refine stage fed by it is fed the best targets
// there are, which proves that the loop turns good targets into a better model. The true view (synth/
// truth_view.h: the true surface, no cars, no noise, the view's sun) is matched to the render's colour space by a
// per-channel affine fit over the render's covered pixels (a C truth + c, least squares), since the render's
// radiometry is the model's reference colour space, not the truth's.

#include <memory>

#include "synth/truth_view.h"
#include "worker/backends.h"

namespace satsplat::synth {

// Fewer covered pixels than this leave the colour fit at the identity (a = 1, c = 0).
inline constexpr int kOracleMinFitPixels = 16;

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
