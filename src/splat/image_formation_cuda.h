#pragma once
// The satellite image formation (image_formation.h) on a CUDA device: image_formation_kernels.h's sequence on the
// CUDA executor (raster_executor_cuda.h), every image in device memory, the host reading the view's sums only.
// The device-resident training step runs it on its own buffers; CudaSatelliteView runs it for host surfels and
// images, the parity check against RenderSatelliteView and RenderSatelliteViewBackwardAdd (float). No CUDA type
// here: compiles without nvcc.

#include <memory>

#include "splat/image_formation.h"

namespace satsplat::splat {

// One view's device buffers (kept and grown across views) on device `device` (0 .. CudaDeviceCount() - 1).
// std::invalid_argument on bad inputs (as RenderSatelliteView's), std::runtime_error on a device failure.
class CudaSatelliteView {
 public:
  explicit CudaSatelliteView(int device);
  ~CudaSatelliteView();
  CudaSatelliteView(const CudaSatelliteView&) = delete;
  CudaSatelliteView& operator=(const CudaSatelliteView&) = delete;

  // RenderSatelliteView on the device; the returned images are host copies (main_geometry with
  // geometry_outputs), its render states empty (the device keeps them for BackwardAdd).
  SatelliteView<float> Render(const Surfels<float>& surfels, const AffineCamera& main, const AffineCamera& sun,
                              const Radiometry& radiometry, const ImageFormationOptions& options);
  // RenderSatelliteViewBackwardAdd for the last Render of the same surfels: grads->surfels (sized like them)
  // added to, its other fields written; `stats` (optional) accumulated.
  void BackwardAdd(const Surfels<float>& surfels, const Radiometry& radiometry,
                   const ImageFormationOptions& options, const Image<float>& grad_rendered,
                   const Image<float>& grad_visibility, SatelliteViewGrads<float>* grads,
                   DensifyStats* stats = nullptr, const OutputGrads<float>* main_output_grads = nullptr);

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace satsplat::splat
