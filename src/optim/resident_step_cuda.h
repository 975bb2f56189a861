#pragma once
// The resident training step (resident_step.h) on a CUDA device: the surfels, their gradient, the Adam moments,
// the views' targets and every render, loss and densification buffer in device memory; the image formation on
// splat's CUDA executor (raster_executor_cuda.h), the losses on their device cores (losses_cuda_kernels.h),
// densification's plan on its (densify_cuda_kernels.h), the step's glue (step_math.h) one thread per element.
// Per step the host reads the losses, the view's radiometric sums, the mean altitude and, at a densification,
// its plan counts. No CUDA type here: compiles without nvcc.

#include <memory>

#include "optim/resident_step.h"

namespace satsplat::optim {

// A ResidentStep on device `device` (0 .. splat::CudaDeviceCount() - 1), named "cuda:<device>";
// std::runtime_error when there is no such device.
std::unique_ptr<ResidentStep> MakeCudaResidentStep(int device, const OptimiseOptions& options,
                                                   double depth_unit_m);

}  // namespace satsplat::optim
