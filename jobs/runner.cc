#include "jobs/runner.h"

#include <fmt/ranges.h>
#include <spdlog/spdlog.h>

#include <algorithm>
#include <cstdint>
#include <ctime>
#include <nlohmann/json.hpp>

#include "io/model_store.h"
#include "io/raster.h"
#include "util/atomic_file.h"
#include "util/error.h"
#include "util/interrupt.h"
#include "util/time.h"
#include "util/timer.h"

namespace satsplat::jobs {
namespace fs = std::filesystem;
using nlohmann::json;

namespace {

constexpr const char* kStageRecordsFile = "stages.json";
constexpr const char* kStageRecordsFormat = "satsplat-stages";

bool KeyMatches(const std::string& key, const std::vector<std::string>& option_keys) {
  return std::any_of(option_keys.begin(), option_keys.end(), [&](const std::string& k) {
    return key == k || (!k.empty() && k.back() == '.' && key.rfind(k, 0) == 0);
  });
}

// The stage records of the job folder; an unreadable file or another version reads as none (every stage
// reruns and the file is rewritten).
json ReadRecords(const fs::path& path) {
  json empty = {{"format", kStageRecordsFormat}, {"version", kStageRecordsVersion}, {"stages", json::array()}};
  if (!fs::exists(path)) return empty;
  try {
    json j = json::parse(ReadTextFile(path));
    if (j.value("format", "") == kStageRecordsFormat && j.value("version", 0) == kStageRecordsVersion &&
        j.contains("stages") && j["stages"].is_array()) {
      return j;
    }
    spdlog::warn("{}: not a stage record file of version {}; every stage reruns", path.string(),
                 kStageRecordsVersion);
  } catch (const std::exception& e) {
    spdlog::warn("{}: unreadable ({}); every stage reruns", path.string(), e.what());
  }
  return empty;
}

const json* FindRecord(const json& records, const std::string& stage) {
  for (const auto& r : records["stages"]) {
    if (r.value("name", "") == stage) return &r;
  }
  return nullptr;
}

void PutRecord(json* records, json record) {
  auto& list = (*records)["stages"];
  for (auto& r : list) {
    if (r.value("name", "") == record["name"]) {
      r = std::move(record);
      return;
    }
  }
  list.push_back(std::move(record));
}

// Whether the stage's outputs are complete, with the reason when they are not.
bool Complete(const JobContext& ctx, const StageIo& io, const json* record, const std::string& hash,
              std::string* why) {
  if (!record) {
    *why = "no record of a completed run";
    return false;
  }
  if (record->value("config_hash", "") != hash) {
    *why = "recorded with another configuration";
    return false;
  }
  for (const auto& out : io.outputs) {
    std::string reason;
    if (!OutputReadsBack(ctx.Out(out), &reason)) {
      *why = out + ": " + reason;
      return false;
    }
  }
  return true;
}

}  // namespace

bool OutputReadsBack(const fs::path& path, std::string* why) {
  auto no = [&](std::string reason) {
    if (why) *why = std::move(reason);
    return false;
  };
  try {
    if (!fs::exists(path)) return no("missing");
    if (fs::file_size(path) == 0) return no("empty");
    const std::string ext = path.extension().string();
    if (ext == ".json") {
      if (!json::accept(ReadTextFile(path))) return no("not valid JSON");
    } else if (ext == ".tif") {
      io::RasterFile(path).CheckReadable();
    } else if (ext == ".h5") {
      (void)io::ReadModelHdf5(path);  // every dataset, as run's TileOutputsValid: centres alone can hide the rest
    }
  } catch (const std::exception& e) {
    return no(e.what());
  }
  return true;
}

std::string StageConfigHash(const JobConfig& config, const std::vector<std::string>& option_keys,
                            const std::string& previous_hash) {
  constexpr std::uint64_t kFnvOffset = 14695981039346656037ull, kFnvPrime = 1099511628211ull;
  std::uint64_t h = kFnvOffset;
  auto add = [&](const std::string& s) {
    for (unsigned char c : s) h = (h ^ c) * kFnvPrime;
    h = (h ^ 0xffu) * kFnvPrime;  // separator: "ab" + "c" differs from "a" + "bc"
  };
  add(previous_hash);
  for (const auto& [key, value] : config.Values()) {
    if (KeyMatches(key, option_keys)) add(key + "=" + value);
  }
  return fmt::format("{:016x}", h);
}

std::string TileIdentity(const TileJobOptions& options) {
  std::string s;
  if (options.tile_utm) {
    const geo::UtmBox& b = *options.tile_utm;
    s += fmt::format("tile={:.17g},{:.17g},{:.17g},{:.17g};", b.e0, b.n0, b.e1, b.n1);
  }
  if (options.tile_epsg != 0) s += fmt::format("epsg={};", options.tile_epsg);
  if (options.heights)
    s += fmt::format("heights={:.17g},{:.17g};", options.heights->first, options.heights->second);
  if (!options.images.empty()) s += fmt::format("images={};", fmt::join(options.images, ","));
  return s;  // "" for a job over the whole dataset with its own extent: the chain starts as it always has
}

std::string StageThatClaimsFolder(const fs::path& out) {
  const json records = ReadRecords(out / kStageRecordsFile);
  for (const auto& r : records["stages"]) {
    if (!r.value("model", "").empty()) return r.value("name", "");
  }
  return "";
}

void DiscardJob(const fs::path& out, const std::vector<std::unique_ptr<Stage>>& stages) {
  fs::remove(out / kStageRecordsFile);
  for (const auto& stage : stages) {
    for (const auto& f : stage->state_files()) fs::remove_all(out / f);  // a file or a folder
  }
}

StageStatus RunStages(JobContext& ctx, const std::vector<std::unique_ptr<Stage>>& stages) {
  const fs::path records_path = ctx.Out(kStageRecordsFile);
  json records = ReadRecords(records_path);
  std::string previous_hash = TileIdentity(ctx.options);
  bool earlier_ran = false;  // a stage that ran makes every later one run: their outputs derive from its
  for (const auto& stage : stages) {
    const std::string name = stage->name();
    if (InterruptRequested()) {
      spdlog::warn("{}: not started: {} arrived; rerun to continue", name, InterruptSignalName());
      return StageStatus::kInterrupted;
    }
    Timer t;  // Ready and Run: the views stage does its work in Ready
    stage->Ready(ctx);
    const StageIo io = stage->io(ctx);
    if (io.reads_model) (void)ctx.LatestModel();  // a clear error before any work
    const std::string hash = StageConfigHash(ctx.config(), stage->option_keys(), previous_hash);
    previous_hash = hash;
    std::string why = "an earlier stage ran";
    if (!earlier_ran && Complete(ctx, io, FindRecord(records, name), hash, &why)) {
      spdlog::info("{}: complete, skipped", name);
    } else {
      for (const auto& in : io.inputs) {
        if (!fs::exists(ctx.Out(in))) Fail("stage '{}' needs {} which no earlier stage wrote", name, in);
      }
      spdlog::info("{}: running ({})", name, why);
      const StageStatus status = stage->Run(ctx);
      if (status == StageStatus::kStopped) {
        spdlog::info("{}: stopped early at the requested point; rerun to resume", name);
        return status;
      }
      if (status == StageStatus::kInterrupted) {
        spdlog::warn("{}: stopped by {}, its state saved; rerun to resume", name, InterruptSignalName());
        return status;
      }
      spdlog::info("{}: done in {:.1f} s", name, t.Seconds());
      earlier_ran = true;
      PutRecord(&records, {{"name", name},
                           {"model", io.model},
                           {"config_hash", hash},
                           {"seconds", t.Seconds()},
                           {"completed_utc", UtcTime::FromPosixSeconds(double(std::time(nullptr))).Iso8601()}});
      WriteTextAtomically(records_path, records.dump(2) + "\n");
    }
    if (!io.model.empty()) {
      ctx.models.push_back({name, ctx.Out(io.model), io.dsm.empty() ? "" : ctx.Out(io.dsm),
                            io.dsm_before.empty() ? "" : ctx.Out(io.dsm_before)});
    }
    if (!io.summary.empty()) ctx.summaries.push_back(ctx.Out(io.summary));
  }
  return StageStatus::kDone;
}

}  // namespace satsplat::jobs
