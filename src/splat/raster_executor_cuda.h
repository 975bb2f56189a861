#pragma once
// The executor of image_formation_kernels.h on a CUDA device (internal to the CUDA backend): buffers in device
// memory, the element kernels of image_formation_math.h, the device rasterizer (rasterizer_cuda_kernels.h's
// Forward and Backward on device arrays) and the device shading (shading_cuda_kernels.h). What crosses to the
// host per call: the entry count of a forward, the view's sums of a backward, the altitude range of the sun
// crop. g++ compiles the sequences that use it; its device code is raster_executor_cuda.cu. Works on the device
// current on the calling thread.

#include <Eigen/Core>

#include "splat/camera.h"
#include "splat/raster_arrays.h"
#include "splat/raster_executor_cuda_kernels.h"
#include "splat/rasterizer.h"
#include "splat/rasterizer_cuda_kernels.h"
#include "splat/shading_math.h"

namespace satsplat::splat::cuda_detail {

class CudaRasterExecutor {
 public:
  template <typename T>
  using Buffer = CudaBuffer<T>;
  using RasterState = DeviceStatePtr;

  template <class F>
  void Launch(long long n, const F& f) {
    LaunchOnDevice(n, f);
  }
  double Sum(const double* v, long long n, long long width) { return SumOnDevice(v, n, width, &sums_); }
  void Copy(void* dst, const void* src, std::size_t bytes) const { CopyBytes(dst, src, bytes); }
  bool FiniteRange(const float* v, long long n, double* lo, double* hi) {
    return FiniteRangeOnDevice(v, n, &values_, lo, hi);
  }
  // Forward on device arrays into device planes (RenderOptions' outputs, depth measure; its backend ignored).
  void Render(const SurfelArrays& surfels, const AffineCamera& camera, const RenderOptions& options,
              const ImagePointers<float>& out, RasterState* state);
  // Backward of the state's forward, the surfels' gradients added into add_into (device), the statistics into
  // `stats` (device, optional); dL/db.
  Eigen::Vector2d RenderBackwardAdd(const SurfelArrays& surfels, const AffineCamera& camera,
                                    const RenderOptions& options, const RasterState& state,
                                    const ImagePointers<const float>& output_grads, const GradArrays& add_into,
                                    const DensifyStatArrays* stats);
  void Shade(const SunMapCoeffs& map, const ShadeConstants<float>& k, const ShadePlanes& in, float* sun_pixel,
             float* sun_altitude_at_pixel, float* visibility, float* rendered);
  void ShadeBackward(const SunMapCoeffs& map, const ShadeConstants<float>& k, const ShadePlanes& in,
                     const float* sun_pixel, const float* sun_altitude_at_pixel, const float* visibility,
                     const float* grad_rendered, const float* grad_visibility, bool receiver_gradient,
                     bool deterministic, float* grad_albedo, float* grad_altitude, float* grad_sun_altitude,
                     double sums[kShadeSums]);

 private:
  CudaBuffer<float> grads_, grad_x0_;
  CudaBuffer<int> entry_count_;
  CudaBuffer<double> values_, sums_;
};

}  // namespace satsplat::splat::cuda_detail
