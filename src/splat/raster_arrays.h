#pragma once
// The rasterizer's inputs and outputs as flat arrays in one memory space (the host's or a device's): what the
// device rasterizer's internals (rasterizer_cuda_kernels.h) and the image formation over an executor
// (image_formation_kernels.h) hand each other. Plain pointers only: no Eigen, no CUDA type, every compiler reads
// it. The layouts are Surfels<float>'s (row-major rows per surfel) and Image's (C x H x W, channel-major).

namespace satsplat::splat {

// Surfels as flat row-major arrays: means 3n, quats 4n, log_scales 2n, opacity_logits n, features n * channels.
struct SurfelArrays {
  int count = 0;
  int channels = 0;
  const float* means = nullptr;
  const float* quats = nullptr;
  const float* log_scales = nullptr;
  const float* opacity_logits = nullptr;
  const float* features = nullptr;
};

// Which outputs a forward renders (RenderOptions' flags).
struct OutputRequest {
  bool features = true, depth = false, alpha = false, normal = false, distortion = false, median = false;
};

// Planes (C x H x W, channel-major) of the outputs or of their gradients; null = not requested (outputs) or zero
// (gradients).
template <typename P>
struct ImagePointers {
  P* features = nullptr;
  P* depth = nullptr;
  P* alpha = nullptr;
  P* normal = nullptr;
  P* distortion = nullptr;
  P* median = nullptr;
};

// Arrays a backward writes, each sized like its SurfelArrays counterpart, plus per surfel the summed dL/dx0 (2n)
// and the number of tile entries (n; 0 = in no tile, invisible).
struct GradArrays {
  float* means = nullptr;
  float* quats = nullptr;
  float* log_scales = nullptr;
  float* opacity_logits = nullptr;
  float* features = nullptr;
  float* grad_x0 = nullptr;
  int* entry_count = nullptr;
};

// DensifyStats' per-surfel arrays (rasterizer.h): sum of |dL/dx0| over views (n), views seen in (n).
struct DensifyStatArrays {
  double* grad2d_norm_sum = nullptr;
  int* visible_count = nullptr;
};

}  // namespace satsplat::splat
