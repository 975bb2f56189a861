#pragma once
// Where the training step runs (docs/architecture.md, "Compute backends"): on a device backend the step is
// resident on its device (optim/resident_step_cuda.h: the surfels, their gradient and moments, the losses and
// densification there, only scalars crossing per step); on the CPU it is Trainer::Step's.

#include <memory>

#include "optim/resident_step.h"
#include "splat/backend.h"

namespace satsplat::compute {

// The resident step for `backend` (null or the CPU: nullptr, the step on the CPU): a CUDA backend's device where
// the build has the CUDA backend. Error for a device backend this build cannot make resident.
std::unique_ptr<optim::ResidentStep> ResidentStepFor(const splat::RasterBackend* backend,
                                                     const optim::OptimiseOptions& options, double depth_unit_m);

}  // namespace satsplat::compute
