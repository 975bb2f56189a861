// CUDA translation unit that instantiates the per-pair math of pair_math.h on the device, so that nvcc checks
// the header on every build where CUDA is found (compile-only on machines without a GPU). The kernels are the
// per-surfel projection and the per-(surfel, pixel) forward and backward that a CUDA backend is built from.
#include "splat/pair_math.h"

namespace satsplat::splat {

// One thread per surfel: the projection and its backward for a unit upstream gradient.
__global__ void ProjectSurfelsKernel(int n, const float* means, const float* quats, const float* log_scales,
                                     const float* logits, PairCamera<float> camera, ProjectedSurfel<float>* out,
                                     float* grad_means) {
  const int i = blockIdx.x * blockDim.x + threadIdx.x;
  if (i >= n) return;
  ProjectSurfel(means + 3 * i, quats + 4 * i, log_scales + 2 * i, logits[i], camera, &out[i],
                static_cast<SurfelFrame<float>*>(nullptr));
  ProjectedGrad<float> g;
  ZeroProjectedGrad(&g);
  g.x0[0] = 1.0f;
  float g_quat[4] = {0, 0, 0, 0}, g_log_scale[2] = {0, 0}, g_logit = 0, g_b[2] = {0, 0};
  BackwardProjectSurfel(means + 3 * i, quats + 4 * i, log_scales + 2 * i, logits[i], camera, g, grad_means + 3 * i,
                        g_quat, g_log_scale, &g_logit, g_b);
}

// One thread per pixel against one surfel: the pair's alpha and its backward for dL/dalpha = 1.
__global__ void EvalPairsKernel(const ProjectedSurfel<float>* surfel, int width, int height, float* alpha,
                                ProjectedGrad<float>* grads) {
  const int col = blockIdx.x * blockDim.x + threadIdx.x;
  const int row = blockIdx.y * blockDim.y + threadIdx.y;
  if (col >= width || row >= height) return;
  PairEval<float> e;
  const bool kept = EvalPair(*surfel, static_cast<float>(col), static_cast<float>(row), &e);
  alpha[row * width + col] = kept ? e.alpha : 0.0f;
  ProjectedGrad<float> g;
  ZeroProjectedGrad(&g);
  if (kept) BackwardPair(*surfel, e, 1.0f, 0.0f, &g);
  grads[row * width + col] = g;
}

}  // namespace satsplat::splat
