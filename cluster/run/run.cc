#include "cluster/run/run.h"

#include <fmt/ranges.h>
#include <spdlog/spdlog.h>

#include <algorithm>
#include <chrono>
#include <ctime>
#include <deque>
#include <mutex>
#include <nlohmann/json.hpp>
#include <optional>
#include <thread>

#include "jobs/tile_job.h"
#include "mosaic/mosaic.h"
#include "tiling/plan.h"
#include "util/atomic_file.h"
#include "util/error.h"
#include "util/folder_lock.h"
#include "util/interrupt.h"
#include "util/time.h"
#include "util/timer.h"

namespace satsplat::cluster {
namespace fs = std::filesystem;
using nlohmann::json;

namespace {

// MPI tags of the queue protocol: a worker sends kTagRequest (its last tile's outcome as JSON, or "{}"), the
// coordinator answers kTagAssign with a tile index or kStop.
constexpr int kTagRequest = 17;
constexpr int kTagAssign = 18;
constexpr int kStop = -1;
// The coordinator's poll interval while nothing happens (it shares a core with rank 0's own worker).
constexpr std::chrono::milliseconds kPollInterval{20};

// Whole seconds: the status file's times need no more (started_s / finished_s carry the fractions).
std::string NowIso() { return UtcTime::FromPosixSeconds(double(std::time(nullptr))).Iso8601(); }

void SendString(const std::string& s, int dest, int tag, MPI_Comm comm) {
  MPI_Send(s.data(), int(s.size()), MPI_CHAR, dest, tag, comm);
}

std::string RecvString(int source, int tag, MPI_Comm comm, MPI_Status* status) {
  MPI_Status probe;
  MPI_Probe(source, tag, comm, &probe);
  int n = 0;
  MPI_Get_count(&probe, MPI_CHAR, &n);
  std::string s(std::size_t(n), '\0');
  MPI_Recv(s.data(), n, MPI_CHAR, probe.MPI_SOURCE, tag, comm, status);
  return s;
}

// Rank 0's setup outcome, shared with every rank so that all start or all stop with the same message.
void ShareOutcome(std::string* error, int rank, MPI_Comm comm) {
  int n = rank == 0 ? int(error->size()) : 0;
  MPI_Bcast(&n, 1, MPI_INT, 0, comm);
  error->resize(std::size_t(n));
  if (n > 0) MPI_Bcast(error->data(), n, MPI_CHAR, 0, comm);
}

struct Outcome {
  int tile = kStop;
  bool ok = false;
  bool interrupted = false;  // stopped by SIGTERM / SIGINT with its checkpoint: "interrupted", not failed
  double seconds = 0;
  std::string message;
};

json OutcomeJson(const Outcome& o) {
  return {{"tile", o.tile},
          {"ok", o.ok},
          {"interrupted", o.interrupted},
          {"seconds", o.seconds},
          {"message", o.message}};
}

Outcome OutcomeFromJson(const std::string& s) {
  const json j = json::parse(s);
  Outcome o;
  o.tile = j.value("tile", kStop);
  o.ok = j.value("ok", false);
  o.interrupted = j.value("interrupted", false);
  o.seconds = j.value("seconds", 0.0);
  o.message = j.value("message", "");
  return o;
}

fs::path TileDir(const fs::path& out, const tiling::Tile& t) { return out / "tiles" / t.id; }

// Runs one tile job; every failure becomes the outcome's message.
Outcome RunTile(const tiling::Plan& plan, int index, const RunOptions& options, int rank) {
  const tiling::Tile& t = plan.tiles[std::size_t(index)];
  Outcome o;
  o.tile = index;
  Timer timer;
  try {
    jobs::TileJobOptions jo;
    jo.dataset = plan.dataset;
    jo.out = TileDir(options.out, t);
    jo.config = options.config;
    jo.tile_utm = t.extent;
    jo.tile_epsg = plan.epsg;
    jo.heights = std::make_pair(plan.h_min, plan.h_max);
    for (const auto& im : t.images) jo.images.push_back(im.name);
    jo.gpu_device = options.gpu_device;
    const int every = options.config.job.log_every;
    jo.on_step = [&t, rank, every](const optim::StepStats& s, int total) {
      if ((s.iteration + 1) % every == 0 || s.iteration + 1 == total) {
        spdlog::info("rank {} tile {}: optimise {}/{} loss {:.4f} psnr {:.2f} dB, {} surfels", rank, t.id,
                     s.iteration + 1, total, s.loss_total, s.psnr, s.surfels);
      }
    };
    const jobs::TileJobResult r = jobs::RunTileJob(jo);
    o.ok = r.complete;
    o.interrupted = r.interrupted;
    if (r.interrupted) {
      o.message = "stopped by " + InterruptSignalName() + " with its checkpoint; run --resume continues it";
    } else if (!r.complete) {
      o.message = "stopped before completion";
    }
  } catch (const std::exception& e) {
    o.ok = false;
    o.message = e.what();
  }
  o.seconds = timer.Seconds();
  if (o.ok) {
    spdlog::info("rank {} tile {}: done in {:.1f} s", rank, t.id, o.seconds);
  } else if (o.interrupted) {
    spdlog::warn("rank {} tile {}: interrupted after {:.1f} s: {}", rank, t.id, o.seconds, o.message);
  } else {
    spdlog::error("rank {} tile {}: failed after {:.1f} s: {}", rank, t.id, o.seconds, o.message);
  }
  return o;
}

// Rank 0's view of the run, written to OUT/status.json after every event.
class Status {
 public:
  Status(const tiling::Plan& plan, const RunOptions& options, int ranks)
      : plan_(plan), path_(options.out / "status.json"), ranks_(ranks) {
    tiles_.resize(plan.tiles.size());
    for (std::size_t i = 0; i < plan.tiles.size(); ++i) {
      tiles_[i] = {{"id", plan.tiles[i].id}, {"state", "pending"}};
    }
  }
  void Set(int tile, const std::string& state, json extra = json::object()) {
    json& t = tiles_[std::size_t(tile)];
    t["state"] = state;
    // Seconds since the run started, for timelines (the ISO times have whole seconds only).
    if (state == "running") t["started_s"] = timer_.Seconds();
    if (state == "done" || state == "failed" || state == "interrupted") t["finished_s"] = timer_.Seconds();
    for (auto it = extra.begin(); it != extra.end(); ++it) t[it.key()] = it.value();
    Write();
  }
  int Count(const std::string& state) const {
    return int(std::count_if(tiles_.begin(), tiles_.end(), [&](const json& t) { return t["state"] == state; }));
  }
  void Write() const {
    json counts = json::object();
    for (const char* s : {"pending", "running", "done", "failed", "interrupted", "skipped"}) counts[s] = Count(s);
    const json j = {{"format", "satsplat-run-status"},
                    {"version", kStatusFormatVersion},
                    {"updated", NowIso()},
                    {"elapsed_s", timer_.Seconds()},
                    {"ranks", ranks_},
                    {"tiles_total", tiles_.size()},
                    {"counts", counts},
                    {"tiles", tiles_}};
    WriteTextAtomically(path_, j.dump(2) + "\n");
  }

 private:
  const tiling::Plan& plan_;
  fs::path path_;
  int ranks_;
  std::vector<json> tiles_;
  Timer timer_;
};

// Rank 0: checks the folder, writes plan.json and job.toml, and decides which tiles to run. Throws on error.
std::deque<int> Prepare(const tiling::Plan& plan, const RunOptions& options, Status* status, RunSummary* summary) {
  const fs::path out = options.out;
  const fs::path status_path = out / "status.json", plan_copy = out / "plan.json", toml_path = out / "job.toml";
  const std::string toml = options.config.ToToml();
  if (fs::exists(status_path) && !options.resume) {
    FailFile(out.string(), "holds a run already (status.json); pass --resume to continue it, or use a new --out");
  }
  if (options.resume && fs::exists(plan_copy)) {
    const tiling::Plan previous = tiling::ReadPlan(plan_copy);
    bool same = previous.tiles.size() == plan.tiles.size() && previous.epsg == plan.epsg;
    for (std::size_t i = 0; same && i < plan.tiles.size(); ++i) {
      const auto &a = previous.tiles[i].extent, &b = plan.tiles[i].extent;
      same =
          previous.tiles[i].id == plan.tiles[i].id && a.e0 == b.e0 && a.n0 == b.n0 && a.e1 == b.e1 && a.n1 == b.n1;
    }
    if (!same) FailFile(plan_copy.string(), "the folder's run has another plan than {}", options.plan.string());
  }
  if (options.resume && fs::exists(toml_path) && !jobs::SameJobConfiguration(toml_path, options.config)) {
    FailFile(toml_path.string(),
             "the folder's run has another configuration; resume with the same --config/--set");
  }
  fs::create_directories(out / "tiles");
  tiling::WritePlan(plan_copy, plan);
  WriteTextAtomically(toml_path, toml);
  std::deque<int> queue;
  summary->tiles = int(plan.tiles.size());
  for (int i = 0; i < int(plan.tiles.size()); ++i) {
    const tiling::Tile& t = plan.tiles[std::size_t(i)];
    if (!t.Runnable()) {
      std::string why;
      for (const auto& f : t.flags) why += (why.empty() ? "" : "; ") + f;
      status->Set(i, "skipped", {{"message", "flagged by the plan: " + why}});
      spdlog::warn("tile {}: skipped, flagged by the plan: {}", t.id, why);
      ++summary->skipped;
      continue;
    }
    std::string why;
    if (options.resume && jobs::TileOutputsValid(TileDir(out, t), options.config, &why)) {
      status->Set(i, "done", {{"reused", true}});
      ++summary->reused;
      continue;
    }
    if (options.resume && fs::exists(TileDir(out, t))) spdlog::info("tile {}: to redo ({})", t.id, why);
    queue.push_back(i);
  }
  status->Write();
  return queue;
}

// Rank 0: serves the queue to the other ranks and to its own worker thread until every worker has stopped.
void Coordinate(const tiling::Plan& plan, const RunOptions& options, std::deque<int> queue, Status* status,
                RunSummary* summary, MPI_Comm comm, int size) {
  std::mutex mu;
  std::vector<std::pair<int, std::optional<Outcome>>> events;  // (rank 0's started tile, finished outcome)
  bool local_finished = false;                                 // rank 0's worker has taken kStop
  // After an interrupt (this rank's signal, or a tile interrupted on any rank) no tile starts: the rest stay
  // pending for `run --resume`.
  bool stopping = false;
  auto take = [&]() -> int {
    std::lock_guard<std::mutex> lock(mu);
    if (InterruptRequested()) stopping = true;
    if (queue.empty() || stopping) {
      local_finished = true;
      return kStop;
    }
    const int t = queue.front();
    queue.pop_front();
    events.emplace_back(t, std::nullopt);
    return t;
  };
  std::thread local([&] {
    for (int t = take(); t != kStop; t = take()) {
      Outcome o = RunTile(plan, t, options, 0);
      std::lock_guard<std::mutex> lock(mu);
      events.emplace_back(t, std::move(o));
    }
  });
  auto record = [&](const Outcome& o, int rank) {
    if (o.tile == kStop) return;
    if (o.ok) {
      ++summary->done;
      status->Set(o.tile, "done", {{"rank", rank}, {"seconds", o.seconds}, {"finished", NowIso()}});
    } else if (o.interrupted) {
      ++summary->interrupted;
      {
        std::lock_guard<std::mutex> lock(mu);
        stopping = true;
      }
      status->Set(o.tile, "interrupted",
                  {{"rank", rank}, {"seconds", o.seconds}, {"finished", NowIso()}, {"message", o.message}});
    } else {
      ++summary->failed;
      status->Set(o.tile, "failed",
                  {{"rank", rank}, {"seconds", o.seconds}, {"finished", NowIso()}, {"message", o.message}});
    }
  };
  int remote_active = size - 1;
  bool local_done = false;
  while (remote_active > 0 || !local_done) {
    bool busy = false;
    {
      std::vector<std::pair<int, std::optional<Outcome>>> mine;
      {
        std::lock_guard<std::mutex> lock(mu);
        mine.swap(events);
      }
      for (const auto& [t, o] : mine) {
        busy = true;
        if (o) {
          record(*o, 0);
        } else {
          status->Set(t, "running", {{"rank", 0}, {"started", NowIso()}});
        }
      }
    }
    if (remote_active > 0) {
      int flag = 0;
      MPI_Status st;
      MPI_Iprobe(MPI_ANY_SOURCE, kTagRequest, comm, &flag, &st);
      if (flag) {
        busy = true;
        const int worker = st.MPI_SOURCE;
        const Outcome o = OutcomeFromJson(RecvString(worker, kTagRequest, comm, &st));
        record(o, worker);
        int next = kStop;
        {
          std::lock_guard<std::mutex> lock(mu);
          if (InterruptRequested()) stopping = true;
          if (!queue.empty() && !stopping) next = queue.front(), queue.pop_front();
        }
        if (next != kStop) status->Set(next, "running", {{"rank", worker}, {"started", NowIso()}});
        MPI_Send(&next, 1, MPI_INT, worker, kTagAssign, comm);
        if (next == kStop) --remote_active;
      }
    }
    if (!local_done) {
      std::lock_guard<std::mutex> lock(mu);
      local_done = local_finished && events.empty();
    }
    if (!busy) std::this_thread::sleep_for(kPollInterval);
  }
  local.join();
  summary->pending = int(queue.size());  // tiles no rank took: the run stopped on a signal
}

}  // namespace

RunSummary RunPlan(const RunOptions& options, MPI_Comm comm) {
  int rank = 0, size = 1;
  MPI_Comm_rank(comm, &rank);
  MPI_Comm_size(comm, &size);
  RunSummary summary;
  std::string error;
  std::optional<tiling::Plan> plan;
  std::optional<Status> status;
  std::deque<int> queue;
  std::optional<FolderLock> lock;  // rank 0 holds the run folder; each tile job locks its own tile folder
  try {
    plan = tiling::ReadPlan(options.plan);
    if (rank == 0) {
      lock.emplace(options.out);
      status.emplace(*plan, options, size);
      queue = Prepare(*plan, options, &*status, &summary);
    }
  } catch (const std::exception& e) {
    error = e.what();
  }
  ShareOutcome(&error, rank, comm);
  if (!error.empty()) throw Error(error);

  if (rank == 0) {
    spdlog::info("run: {} tiles on {} rank(s): {} to run, {} reused, {} skipped", summary.tiles, size,
                 queue.size(), summary.reused, summary.skipped);
    Coordinate(*plan, options, std::move(queue), &*status, &summary, comm, size);
    status->Write();
  } else {
    Outcome last;
    for (;;) {
      SendString(OutcomeJson(last).dump(), 0, kTagRequest, comm);
      int tile = kStop;
      MPI_Recv(&tile, 1, MPI_INT, 0, kTagAssign, comm, MPI_STATUS_IGNORE);
      if (tile == kStop) break;
      last = RunTile(*plan, tile, options, rank);
    }
  }
  // Every rank exits with the interrupted status when rank 0's run stopped on a signal.
  MPI_Bcast(&summary.interrupted, 1, MPI_INT, 0, comm);
  MPI_Bcast(&summary.pending, 1, MPI_INT, 0, comm);
  return summary;
}

int MosaicRun(const fs::path& out, double blend_band_m) {
  const fs::path plan_path = out / "plan.json", toml_path = out / "job.toml";
  if (!fs::exists(plan_path))
    FailFile(out.string(), "is not a run folder (no plan.json); run `satsplat run` first");
  const tiling::Plan plan = tiling::ReadPlan(plan_path);
  jobs::JobConfig config;
  if (fs::exists(toml_path)) config.LoadToml(toml_path);
  std::vector<mosaic::MosaicTile> tiles;
  std::vector<std::string> missing;
  for (const tiling::Tile& t : plan.tiles) {
    std::string why;
    if (!jobs::TileOutputsValid(TileDir(out, t), config, &why)) {
      missing.push_back(t.id);
      continue;
    }
    tiles.push_back({t.id, t.centre_e, t.centre_n, TileDir(out, t) / "dsm.tif", TileDir(out, t) / "model.h5"});
  }
  if (tiles.empty()) FailFile(out.string(), "has no complete tile to mosaic");
  if (!missing.empty()) {
    spdlog::warn(
        "mosaic: {} of {} tiles are incomplete and left out (their cells come from the neighbours or are "
        "nodata): {}",
        missing.size(), plan.tiles.size(), fmt::join(missing, ", "));
  }
  const fs::path dir = out / "mosaic";
  fs::create_directories(dir);
  mosaic::MosaicGrid grid;
  grid.epsg = plan.epsg;
  grid.gsd = config.exports.dsm_gsd_m;
  grid.e0 = plan.aoi.e0, grid.n1 = plan.aoi.n1;
  grid.width = int(std::lround(plan.aoi.Width() / grid.gsd));
  grid.height = int(std::lround(plan.aoi.Height() / grid.gsd));
  mosaic::DsmMosaicOptions mo;
  mo.blend_band_m = blend_band_m;
  const auto ds = mosaic::MosaicDsm(tiles, grid, mo, dir / "dsm.tif");
  const Eigen::Vector3d origin(std::round(0.5 * (plan.aoi.e0 + plan.aoi.e1)),
                               std::round(0.5 * (plan.aoi.n0 + plan.aoi.n1)), std::round(plan.h_min));
  const auto gs = mosaic::MergeGaussians(tiles, plan.epsg, origin, dir / "gaussians.h5", dir / "gaussians.ply");
  const json report = {{"format", "satsplat-mosaic"},
                       {"version", 1},
                       {"tiles_used", tiles.size()},
                       {"tiles_missing", missing},
                       {"blend_band_m", blend_band_m},
                       {"dsm",
                        {{"path", (dir / "dsm.tif").string()},
                         {"width", grid.width},
                         {"height", grid.height},
                         {"gsd_m", grid.gsd},
                         {"valid_cells", ds.valid_cells},
                         {"seconds", ds.seconds}}},
                       {"gaussians",
                        {{"h5", (dir / "gaussians.h5").string()},
                         {"ply", (dir / "gaussians.ply").string()},
                         {"read", gs.read},
                         {"kept", gs.kept},
                         {"origin_utm_h", {origin.x(), origin.y(), origin.z()}},
                         {"seconds", gs.seconds}}}};
  WriteTextAtomically(dir / "mosaic.json", report.dump(2) + "\n");
  spdlog::info("mosaic: {} tiles -> {} ({}x{}, {} valid cells, {:.1f} s); {} of {} Gaussians kept -> {}",
               tiles.size(), (dir / "dsm.tif").string(), grid.width, grid.height, ds.valid_cells, ds.seconds,
               gs.kept, gs.read, (dir / "gaussians.h5").string());
  return int(tiles.size());
}

}  // namespace satsplat::cluster
