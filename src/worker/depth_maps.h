#pragma once
// Monocular depth maps for a dataset through a worker's `depth` op (`satsplat depth`, docs/formats.md, "Depth
// maps from a worker"): for every image, its visible picture (io::ReadVisibleWindow, the colours the optimise
// stage trains on) goes to the worker, and what comes back is written as <out>/<image name>.tif, one Float32 band
// of the image's size holding relative depth (larger = further), the form the dataset reader finds in depth/ and
// the optimise stage's Pearson term reads.

#include <filesystem>
#include <string>
#include <vector>

#include "io/dataset.h"
#include "io/raster.h"
#include "worker/protocol.h"

namespace satsplat::worker {

class WorkerClient;

// A worker's depth map in satsplat's convention (larger = further): depth as it is; disparity (larger = nearer,
// Depth Anything V2's relative output) as max(disparity) - disparity. A relative network's disparity is known up
// to a scale and a shift, so 1 / disparity is not depth; its negation is, up to the same affine map, wherever
// the depth range of a view is small against its distance (an affine satellite camera's), and the Pearson term
// is blind to that affine map. The map must be one finite band.
io::Image ToSatsplatDepth(io::Image map, DepthKind kind);

// The depth map of one picture (its visible bands on [0, 1], as io::ReadVisibleWindow gives them) from the
// worker, in satsplat's convention and the picture's size. The worker's input and output files live in
// `scratch_dir` (which must exist) and are removed. `worker_seconds` (optional) is increased by the worker's
// own time. Error naming the worker's output file when it is not a depth map; the client's errors otherwise.
io::Image DepthOfPicture(WorkerClient& client, const io::Image& picture, const std::filesystem::path& scratch_dir,
                         const std::string& name, double* worker_seconds = nullptr, DepthKind* kind = nullptr);

// The largest image `satsplat depth` sends a worker whole (8,000 x 8,000 pixels): its picture costs about 20 bytes
// a pixel in memory and 12 on disk for the worker's input, and a monocular network resizes it to a few hundred
// pixels anyway. Larger deliveries get their depth per tile: the tile job asks the worker for each view's window
// (`depth.worker`).
inline constexpr double kMaxDepthPicturePixels = 64e6;

// FileError naming the image's file when it is larger than kMaxDepthPicturePixels, saying what to do instead.
void CheckDepthPictureSize(const io::SatImage& image);

struct DepthMapsResult {
  std::vector<std::filesystem::path> written;  // <out>/<name>.tif, in the dataset's order
  double worker_seconds = 0.0;                 // the worker's own time, all images
};

// Writes the depth map of every image of `dataset` under `out_dir` (created when missing; maps already there
// are replaced); every image is checked first (its file, CheckDepthPictureSize). All maps are made in a staging
// folder beside out_dir and moved in at the end: on any failure (an image without its file, the worker failing)
// nothing is added to out_dir. `client` must be started and have the `depth` capability.
DepthMapsResult WriteDepthMaps(const io::Dataset& dataset, WorkerClient& client,
                               const std::filesystem::path& out_dir);

}  // namespace satsplat::worker
