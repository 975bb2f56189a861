#pragma once
// Walks a tile job's stages in order: Ready on each, then Run unless its outputs are complete, recording each
// completed stage's configuration hash and timing in OUT/stages.json (after its outputs, so a record means the
// outputs were all written). A stage is complete when every output reads back valid and its record's hash
// matches; the hash chains the stage's own option values to the hash of the stage before it. A stage that runs
// makes every later stage run too (their outputs derive from its).
//
// OUT/stages.json  {"format": "satsplat-stages", "version": 1, "stages": [{"name", "config_hash", "seconds",
//                  "model", "completed_utc"}, ...]}   (docs/formats.md, "Stage records")

#include <memory>
#include <string>
#include <vector>

#include "jobs/stage.h"

namespace satsplat::jobs {

// Version of OUT/stages.json; a file of another version is ignored (every stage reruns).
inline constexpr int kStageRecordsVersion = 1;

// Hash of a stage's option values (config.Values() filtered by option_keys) chained to the previous stage's
// hash: 64-bit FNV-1a, as 16 hex digits.
std::string StageConfigHash(const JobConfig& config, const std::vector<std::string>& option_keys,
                            const std::string& previous_hash);

// What a tile job is made over besides its configuration (TileJobOptions: the tile's extent and zone, the height
// range, the images it is told to use), the start of the stages' hash chain: a plan whose tile extents, heights
// or image lists changed reruns the tile's stages instead of reusing outputs made over another area.
std::string TileIdentity(const TileJobOptions& options);

// The first recorded stage of the job in `out` that wrote a model: the folder holds work a new configuration
// would lose. "" when none (no stage recorded, or only stages without a model, such as views).
std::string StageThatClaimsFolder(const std::filesystem::path& out);
// Forgets the job in `out`: its stage records and the stages' state files (checkpoints), so that every stage
// runs again and none resumes from the earlier job's state. Outputs are left to be overwritten atomically.
void DiscardJob(const std::filesystem::path& out, const std::vector<std::unique_ptr<Stage>>& stages);

// Runs the stages in order. Returns kDone when every stage is complete, or the status of the stage that stopped
// early (kStopped on request, kInterrupted on SIGTERM / SIGINT; the job is incomplete). An interrupt that arrives
// between stages stops the job before the next stage that would run.
StageStatus RunStages(JobContext& ctx, const std::vector<std::unique_ptr<Stage>>& stages);

}  // namespace satsplat::jobs
