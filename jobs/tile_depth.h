#pragma once
// Monocular depth of the training views from a model worker's `depth` op (depth.worker; docs/formats.md, "Depth
// maps from a worker"), for the images without a depth/<image>.tif of their own. The worker gets each view's
// window, the picture the view trains on (never the whole image, which can be 40k x 40k), and its map, turned
// into satsplat's convention (larger = further), is kept in the tile's folder as depth/<image>.tif beside a record
// depth/<image>.json of the window and the worker, so that a rerun of the job reuses it and asks the worker
// again only when the window or the worker changed. The worker starts on the first view that needs it: a job
// whose maps are all current starts none.

#include <filesystem>
#include <memory>
#include <string>

#include "jobs/config.h"
#include "splat/camera.h"

namespace satsplat::worker {
class WorkerClient;
}

namespace satsplat::jobs {

class TileDepth {
 public:
  // `dir`: the folder of the maps and records (created on the first map); `worker_log`: the worker's stderr.
  // `gpu_device`: the rank's GPU for the worker (TileJobOptions::gpu_device).
  TileDepth(DepthConfig config, std::filesystem::path dir, std::filesystem::path worker_log, int gpu_device = -1);
  ~TileDepth();
  TileDepth(const TileDepth&) = delete;
  TileDepth& operator=(const TileDepth&) = delete;

  // The depth map (1 x H x W) of image `name`'s window at (c0, r0) whose picture is `target` (3 x H x W on
  // [0, 1]). Error naming the worker when it cannot start or lacks `depth`; the client's errors otherwise.
  splat::Image<float> Depth(const std::string& name, const splat::Image<float>& target, int c0, int r0);

  int requests() const { return requests_; }
  int reused() const { return reused_; }
  double worker_seconds() const { return worker_seconds_; }

 private:
  worker::WorkerClient& Client();

  DepthConfig config_;
  std::filesystem::path dir_, worker_log_;
  int gpu_device_ = -1;
  std::unique_ptr<worker::WorkerClient> client_;
  int requests_ = 0, reused_ = 0;
  double worker_seconds_ = 0;
};

}  // namespace satsplat::jobs
