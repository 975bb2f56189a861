#pragma once
// Checkpoints of the training stages: the model, the optimiser's moments per parameter group, the iteration, the
// RNG state and the epoch order, enough to resume bit for bit (docs/formats.md, "Checkpoint").

#include <filesystem>

#include "optim/trainer.h"

namespace satsplat::jobs {

void WriteCheckpoint(const std::filesystem::path& path, const optim::TrainerState& state);  // atomic
// FileError naming `path` when a dataset or attribute is missing or the arrays disagree.
optim::TrainerState ReadCheckpoint(const std::filesystem::path& path);

}  // namespace satsplat::jobs
