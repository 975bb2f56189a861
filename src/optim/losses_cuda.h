#pragma once
// The losses' per-pixel work (losses.h) on a CUDA device: loss_math.h's maths one thread per pixel, the SSIM
// window as the CPU's two separable passes with the same float taps and borders, every sum a fixed-order
// reduction (the same value on every run). Host images in and out: the kernels are those a device-resident
// training step launches on its render outputs (losses_cuda_kernels.h's device cores); these entry points are
// their parity checks against the CPU losses for float. Errors as the CPU losses' (satsplat::Error naming the
// function for a shape mismatch), std::runtime_error on a device failure. No CUDA type here: compiles without
// nvcc.

#include <Eigen/Core>

#include "splat/camera.h"
#include "splat/surfels.h"

namespace satsplat::optim {

// ImageLoss on device `device` (0 .. CudaDeviceCount() - 1).
double ImageLossCuda(int device, const splat::Image<float>& pred, const splat::Image<float>& target,
                     const splat::Image<float>* mask, double lambda_ssim, splat::Image<float>* grad);
// ShadowEntropyLoss and DistortionLoss on the device.
double ShadowEntropyLossCuda(int device, const splat::Image<float>& visibility, const splat::Image<float>* mask,
                             splat::Image<float>* grad);
double DistortionLossCuda(int device, const splat::Image<float>& distortion, const splat::Image<float>* mask,
                          splat::Image<float>* grad);
// OpacityEntropyLoss on the device.
double OpacityEntropyLossCuda(int device, const Eigen::VectorXf& opacity_logits, Eigen::VectorXf* grad);
// PearsonDepthLoss on the device.
double PearsonDepthLossCuda(int device, const splat::Image<float>& rendered, const splat::Image<float>& mono,
                            const splat::Image<float>* mask, splat::Image<float>* grad);

// NormalConsistencyLoss on the device.
double NormalConsistencyLossCuda(int device, const splat::Image<float>& normal_blend,
                                 const splat::Image<float>& alpha, const splat::Image<float>& altitude,
                                 const splat::AffineCamera& camera, const splat::Image<float>* mask,
                                 splat::Image<float>* grad_normal, splat::Image<float>* grad_alpha,
                                 splat::Image<float>* grad_altitude);

}  // namespace satsplat::optim
