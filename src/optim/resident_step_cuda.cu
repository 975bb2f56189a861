// LaunchOnDevice (splat/launch_on_device.cuh) for the resident step's element kernels: step_math.h's glue and
// densify_kernels.h's per-surfel work (the image formation's are splat's, raster_executor_cuda.cu).
#include "optim/densify_kernels.h"
#include "optim/step_math.h"
#include "splat/image_formation_math.h"
#include "splat/launch_on_device.cuh"

namespace satsplat::splat::cuda_detail {

namespace sk = optim::step_kernels;
namespace dk = optim::kernels;

template void LaunchOnDevice(long long, const sk::Fill<float>&);
template void LaunchOnDevice(long long, const sk::Fill<double>&);
template void LaunchOnDevice(long long, const sk::Fill<int>&);
template void LaunchOnDevice(long long, const sk::Scale&);
template void LaunchOnDevice(long long, const sk::WeightedAdd&);
template void LaunchOnDevice(long long,
                             const splat::image_formation_detail::NormaliseByAlphaBackwardFn<float, true>&);
template void LaunchOnDevice(long long, const sk::ViewDepth&);
template void LaunchOnDevice(long long, const sk::SquaredError&);
template void LaunchOnDevice(long long, const sk::MaskWeight&);
template void LaunchOnDevice(long long, const sk::Reached&);
template void LaunchOnDevice(long long, const sk::AddWhereReached&);
template void LaunchOnDevice(long long, const sk::ClampUnit&);
template void LaunchOnDevice(long long, const sk::AdamStep&);
template void LaunchOnDevice(long long, const sk::MeanZTerm&);
template void LaunchOnDevice(long long, const sk::CorrectedAlbedo&);
template void LaunchOnDevice(long long, const sk::CorrectedAlbedoBackward&);
template void LaunchOnDevice(long long, const sk::Column&);
template void LaunchOnDevice(long long, const dk::AccumulateViewStats&);
template void LaunchOnDevice(long long, const dk::ApplyDensifyPlan&);
template void LaunchOnDevice(long long, const dk::ApplyDensifyMoments&);

}  // namespace satsplat::splat::cuda_detail
