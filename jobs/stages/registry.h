#pragma once
// The tile job's stages by name: an explicit table of the built-in stages (no static-initialisation
// registration, which static libraries drop) and extension stages registered at run time before a job starts.
// `job.stages` lists the pipeline by these names.

#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "jobs/stage.h"

namespace satsplat::jobs {

struct StageFactory {
  std::string name;
  std::string doc;  // one line for --help-config and the docs
  std::function<std::unique_ptr<Stage>()> make;
};

// The default pipeline: stereo, views, initialise, optimise, refine, export.
const std::vector<std::string>& DefaultPipeline();
// Adds a stage (a test's, a plugin's) to the registry; Error when the name is taken. Thread-safe.
void RegisterStage(StageFactory factory);
// Error naming the unknown stage and the known ones.
std::unique_ptr<Stage> MakeStage(const std::string& name);
bool IsRegisteredStage(const std::string& name);
std::vector<StageFactory> RegisteredStages();

// The built-in stages (jobs/stages/<name>.cc).
std::unique_ptr<Stage> MakeStereoStage();
std::unique_ptr<Stage> MakeViewsStage();
std::unique_ptr<Stage> MakeInitialiseStage();
std::unique_ptr<Stage> MakeOptimiseStage();
std::unique_ptr<Stage> MakeRefineStage();
std::unique_ptr<Stage> MakeExportStage();

}  // namespace satsplat::jobs
