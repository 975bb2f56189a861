#include "jobs/tile_depth.h"

#include <fmt/format.h>
#include <spdlog/spdlog.h>
#include <unistd.h>

#include <cstdlib>
#include <nlohmann/json.hpp>

#include "io/raster.h"
#include "util/atomic_file.h"
#include "util/error.h"
#include "worker/client.h"
#include "worker/depth_maps.h"
#include "worker/process.h"

namespace satsplat::jobs {
namespace fs = std::filesystem;
using nlohmann::json;

namespace {

constexpr const char* kRecordFormat = "satsplat-tile-depth";
constexpr int kRecordVersion = 1;

}  // namespace

TileDepth::TileDepth(DepthConfig config, fs::path dir, fs::path worker_log, int gpu_device)
    : config_(std::move(config)),
      dir_(std::move(dir)),
      worker_log_(std::move(worker_log)),
      gpu_device_(gpu_device) {}

TileDepth::~TileDepth() {
  if (client_) {
    try {
      client_->Shutdown();
    } catch (...) {  // the destructor of the client ends the process in any case
    }
  }
}

worker::WorkerClient& TileDepth::Client() {
  if (client_) return *client_;
  worker::WorkerOptions wo;
  wo.command = worker::SplitCommand(config_.worker);
  wo.model_dir = config_.model_dir;
  wo.request_timeout_s = config_.request_timeout_s;
  wo.required_ops = {worker::Op::kDepth};
  wo.environment = worker::CudaVisibleDevices(gpu_device_, std::getenv("CUDA_VISIBLE_DEVICES"));
  wo.log_path = worker_log_.string();
  auto client = std::make_unique<worker::WorkerClient>(wo);
  try {
    client->Start();
  } catch (const Error& e) {
    Fail("views: the depth worker (depth.worker = \"{}\") cannot start: {}", config_.worker, e.what());
  }
  spdlog::info("views: depth worker '{}' (backend '{}') ready", config_.worker, client->handshake().backend);
  client_ = std::move(client);
  return *client_;
}

splat::Image<float> TileDepth::Depth(const std::string& name, const splat::Image<float>& target, int c0, int r0) {
  SATSPLAT_CHECK(target.channels == 3, "TileDepth: a view's picture has 3 channels, got {}", target.channels);
  const int w = target.width, h = target.height;
  const fs::path map_path = dir_ / (name + ".tif"), record_path = dir_ / (name + ".json");
  const json record = {{"format", kRecordFormat},  {"version", kRecordVersion}, {"image", name},
                       {"window", {c0, r0, w, h}}, {"worker", config_.worker},  {"model_dir", config_.model_dir}};
  splat::Image<float> depth(1, h, w);
  // A kept map whose record matches: no request. Anything else (no record, another window or worker, a map that
  // does not read back) asks the worker again.
  if (fs::is_regular_file(record_path) && fs::is_regular_file(map_path)) {
    try {
      if (json::parse(ReadTextFile(record_path)) == record) {
        const io::Image kept = io::RasterFile(map_path).Read();
        if (kept.bands == 1 && kept.width == w && kept.height == h) {
          std::copy(kept.data.begin(), kept.data.end(), depth.data.begin());
          ++reused_;
          return depth;
        }
      }
    } catch (const std::exception& e) {
      spdlog::warn("views: {} does not read back ({}); asking the depth worker again", map_path.string(),
                   e.what());
    }
  }
  io::Image picture(w, h, 3);
  std::copy(target.data.begin(), target.data.end(), picture.data.begin());  // both plane after plane
  fs::create_directories(dir_);
  const fs::path scratch = dir_ / fmt::format(".scratch-{}", ::getpid());
  fs::create_directories(scratch);
  io::Image map;
  try {
    map = worker::DepthOfPicture(Client(), picture, scratch, name, &worker_seconds_);
  } catch (...) {
    std::error_code ec;
    fs::remove_all(scratch, ec);
    throw;
  }
  fs::remove_all(scratch);
  ++requests_;
  io::GeoTiffOptions options;
  options.type = io::SampleType::kFloat32;
  // The map first, its record after it: a record names only a map that is complete.
  fs::remove(record_path);
  io::WriteGeoTiff(map_path, map, options);
  WriteTextAtomically(record_path, record.dump(2) + "\n");
  std::copy(map.data.begin(), map.data.end(), depth.data.begin());
  return depth;
}

}  // namespace satsplat::jobs
