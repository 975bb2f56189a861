#include "compute/resident.h"

#include "util/error.h"

#ifdef SATSPLAT_WITH_CUDA_BACKEND
#include "optim/resident_step_cuda.h"
#endif

namespace satsplat::compute {

std::unique_ptr<optim::ResidentStep> ResidentStepFor(const splat::RasterBackend* backend,
                                                     const optim::OptimiseOptions& options, double depth_unit_m) {
  if (backend == nullptr || !backend->on_device()) return nullptr;
#ifdef SATSPLAT_WITH_CUDA_BACKEND
  if (backend->device() >= 0) return optim::MakeCudaResidentStep(backend->device(), options, depth_unit_m);
#endif
  Fail("compute: the backend {} runs on a device this build cannot make the training step resident on",
       backend->name());
}

}  // namespace satsplat::compute
