#include "jobs/stages/registry.h"

#include <fmt/format.h>

#include <mutex>

#include "util/error.h"

namespace satsplat::jobs {
namespace {

// The built-in stages, an explicit table.
std::vector<StageFactory> BuiltinStages() {
  return {
      {"stereo",
       "the initial DSM from the images alone: tie points, RPC bias adjustment, pairs, SGM, fusion (paper: "
       "photogrammetric initialization); nothing with initialise.method = dsm",
       MakeStereoStage},
      {"views", "tile frame and box from the initial DSM, one training view per image that sees the tile",
       MakeViewsStage},
      {"initialise",
       "surfels from the initial DSM, albedo from the images (paper: photogrammetric initialization)",
       MakeInitialiseStage},
      {"optimise", "geometric optimisation with shadows, depth prior, multi-scale refinement (paper)",
       MakeOptimiseStage},
      {"refine", "shadow-guided generative refinement: pseudo views refined by a worker, then fine-tuning (paper)",
       MakeRefineStage},
      {"export", "DSM, model (HDF5, PLY), renders and metrics.json of the latest model", MakeExportStage},
  };
}

struct Registry {
  std::mutex mutex;
  std::vector<StageFactory> stages = BuiltinStages();
};

Registry& TheRegistry() {
  static Registry registry;
  return registry;
}

}  // namespace

const std::vector<std::string>& DefaultPipeline() {
  static const std::vector<std::string> pipeline = {"stereo", "views", "initialise", "optimise", "refine",
                                                     "export"};
  return pipeline;
}

void RegisterStage(StageFactory factory) {
  Registry& r = TheRegistry();
  std::lock_guard lock(r.mutex);
  for (const auto& s : r.stages) {
    if (s.name == factory.name) Fail("a stage named '{}' is registered already", factory.name);
  }
  if (factory.name.empty() || factory.name.find_first_of(", \t") != std::string::npos) {
    Fail("stage name '{}' must be one word", factory.name);
  }
  r.stages.push_back(std::move(factory));
}

std::vector<StageFactory> RegisteredStages() {
  Registry& r = TheRegistry();
  std::lock_guard lock(r.mutex);
  return r.stages;
}

bool IsRegisteredStage(const std::string& name) {
  for (const auto& s : RegisteredStages()) {
    if (s.name == name) return true;
  }
  return false;
}

std::unique_ptr<Stage> MakeStage(const std::string& name) {
  std::vector<std::string> known;
  for (const auto& s : RegisteredStages()) {
    if (s.name == name) return s.make();
    known.push_back(s.name);
  }
  Fail("unknown stage '{}' (known: {})", name, fmt::join(known, ", "));
}

}  // namespace satsplat::jobs
