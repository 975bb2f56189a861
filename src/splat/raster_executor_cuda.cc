// The host side of the CUDA executor of image_formation_kernels.h (raster_executor_cuda.h).
#include "splat/raster_executor_cuda.h"

#include <climits>
#include <stdexcept>
#include <string>

#include "splat/raster_host.h"
#include "splat/rasterizer_cuda.h"
#include "splat/shading_cuda_kernels.h"

namespace satsplat::splat::cuda_detail {

void CudaRasterExecutor::Render(const SurfelArrays& surfels, const AffineCamera& camera,
                                const RenderOptions& options, const ImagePointers<float>& out,
                                RasterState* state) {
  // The kernels index the arrays with int (4 i for the quaternions, C i for the features): RenderCuda's check.
  if (surfels.count > kMaxCudaSurfels || (surfels.channels > 0 && surfels.count > INT_MAX / surfels.channels)) {
    throw std::invalid_argument("splat CUDA executor: " + std::to_string(surfels.count) +
                                " surfels are more than the device rasterizer indexes (" +
                                std::to_string(kMaxCudaSurfels) + ")");
  }
  const OutputRequest request = raster_host::OutputRequestOf(options);
  Forward(surfels, MakePairCamera<float>(camera, options.depth_measure), camera.width, camera.height, request, out,
          state);
}

Eigen::Vector2d CudaRasterExecutor::RenderBackwardAdd(const SurfelArrays& surfels, const AffineCamera& camera,
                                                      const RenderOptions& options, const RasterState& state,
                                                      const ImagePointers<const float>& output_grads,
                                                      const GradArrays& add_into, const DensifyStatArrays* stats) {
  if (state == nullptr) throw std::invalid_argument("splat CUDA executor: the state holds no forward");
  const StateInfo info = Info(*state);
  if (!info.valid || info.count != surfels.count || info.channels != surfels.channels ||
      info.width != camera.width || info.height != camera.height) {
    throw std::invalid_argument(
        "splat CUDA executor: the state is not a finished forward of these surfels and camera");
  }
  // The CPU refuses these too (RenderBackward); on the device they would read arrays the forward did not make.
  if (output_grads.distortion != nullptr && !info.distortion) {
    throw std::invalid_argument("splat CUDA executor: a distortion gradient without a distortion forward");
  }
  if (output_grads.features != nullptr && !info.features) {
    throw std::invalid_argument("splat CUDA executor: a feature gradient without a features forward");
  }
  const long long n = surfels.count, c = surfels.channels;
  float* g = grads_.Get(static_cast<std::size_t>(n * (10 + c)));
  GradArrays out;
  out.means = g;
  out.quats = g + 3 * n;
  out.log_scales = g + 7 * n;
  out.opacity_logits = g + 9 * n;
  out.features = g + 10 * n;
  out.grad_x0 = grad_x0_.Get(2 * static_cast<std::size_t>(n));
  out.entry_count = entry_count_.Get(static_cast<std::size_t>(n));
  Backward(*state, output_grads, options.deterministic, out);
  AddOnDevice(add_into.means, out.means, 3 * n);
  AddOnDevice(add_into.quats, out.quats, 4 * n);
  AddOnDevice(add_into.log_scales, out.log_scales, 2 * n);
  AddOnDevice(add_into.opacity_logits, out.opacity_logits, n);
  AddOnDevice(add_into.features, out.features, c * n);
  double b[2];
  BackwardSumsOnDevice(out.grad_x0, out.entry_count, n, raster_host::kSumBlock, &values_,
                       stats != nullptr ? stats->grad2d_norm_sum : nullptr,
                       stats != nullptr ? stats->visible_count : nullptr, b);
  return Eigen::Vector2d(b[0], b[1]);
}

void CudaRasterExecutor::Shade(const SunMapCoeffs& map, const ShadeConstants<float>& k, const ShadePlanes& in,
                               float* sun_pixel, float* sun_altitude_at_pixel, float* visibility,
                               float* rendered) {
  ShadeOnDevice(map, k, in, sun_pixel, sun_altitude_at_pixel, visibility, rendered);
}

void CudaRasterExecutor::ShadeBackward(const SunMapCoeffs& map, const ShadeConstants<float>& k,
                                       const ShadePlanes& in, const float* sun_pixel,
                                       const float* sun_altitude_at_pixel, const float* visibility,
                                       const float* grad_rendered, const float* grad_visibility,
                                       bool receiver_gradient, bool deterministic, float* grad_albedo,
                                       float* grad_altitude, float* grad_sun_altitude, double sums[kShadeSums]) {
  ShadeBackwardOnDevice(map, k, in, sun_pixel, sun_altitude_at_pixel, visibility, grad_rendered, grad_visibility,
                        receiver_gradient, deterministic, grad_albedo, grad_altitude, grad_sun_altitude, sums);
}

}  // namespace satsplat::splat::cuda_detail
