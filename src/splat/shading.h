#pragma once
// The per-pixel pass of the satellite image formation (image_formation.h, steps 3-5) over whole images, forward
// and backward: the CPU implementation, the reference of the device's (shading_cuda.h). Both call the per-pixel
// functions of shading_math.h. RenderSatelliteView renders the two views and calls these in between.

#include <Eigen/Core>

#include "splat/camera.h"
#include "splat/shading_math.h"
#include "splat/surfels.h"

namespace satsplat::splat {

// q(x)'s coefficients for a main and a sun camera: K, k from [W_main; e_z]^-1 and W_sun. std::invalid_argument
// (prefixed by `what`) when the main camera cannot resolve ground x, y from a pixel and an altitude.
SunMapCoeffs SunMapOf(const AffineCamera& main, const AffineCamera& sun, const char* what);

// The images the shading reads: the main view's albedo (3 x H x W, or more channels of which 0..2 are read),
// the altitude A each pixel sees (1 x H x W) and the sun render's altitude S (1 x Hs x Ws).
template <typename T>
struct ShadeInputs {
  const Image<T>* albedo = nullptr;
  const Image<T>* altitude = nullptr;
  const Image<T>* sun_altitude = nullptr;
};

// What the forward pass writes, all H x W: q(x) (2 channels), D_sun (1), V (1), R (3).
template <typename T>
struct Shaded {
  Image<T> sun_pixel, sun_altitude_at_pixel, visibility, rendered;
};

// The forward's images the backward reads (those of a Shaded or of a SatelliteView).
template <typename T>
struct ShadedView {
  const Image<T>* sun_pixel = nullptr;
  const Image<T>* sun_altitude_at_pixel = nullptr;
  const Image<T>* visibility = nullptr;
};

// The backward's results: dL/dalbedo (`albedo_channels` x H x W, channels 3 and up zero), dL/dA (1 x H x W),
// dL/dS (1 x Hs x Ws), and the view's sums: dL/dC, dL/dc, dL/dL_a and dL/dq summed over the pixels.
template <typename T>
struct ShadeGrads {
  Image<T> albedo, altitude, sun_altitude;
  Eigen::Matrix3d gain = Eigen::Matrix3d::Zero();
  Eigen::Vector3d bias = Eigen::Vector3d::Zero();
  Eigen::Vector3d ambient = Eigen::Vector3d::Zero();
  Eigen::Vector2d q = Eigen::Vector2d::Zero();
};

// Rows per block of the CPU backward's per-pixel loop: the blocks' sums are added in block order, so the sums do
// not depend on the thread count.
inline constexpr int kShadeRowBlock = 8;

// The forward pass; the inputs must be consistent (std::invalid_argument naming the image otherwise).
template <typename T>
Shaded<T> ShadeCpu(const SunMapCoeffs& map, const ShadeConstants<T>& k, const ShadeInputs<T>& in);

// The backward pass for dL/dR (3 x H x W) and dL/dV (1 x H x W, or empty: zero). The scatter of dL/dD_sun into
// dL/dS runs in pixel order (y0x0, y0x1, y1x0, y1x1 per pixel), the sums per kShadeRowBlock rows then in block
// order: deterministic on any thread count.
template <typename T>
ShadeGrads<T> ShadeBackwardCpu(const SunMapCoeffs& map, const ShadeConstants<T>& k, const ShadeInputs<T>& in,
                               const ShadedView<T>& shaded, const Image<T>& grad_rendered,
                               const Image<T>& grad_visibility, bool receiver_gradient, int albedo_channels = 3);

// Checks of the shapes ShadeCpu and ShadeBackwardCpu need (shared with the device's): std::invalid_argument
// naming `what` and the image.
template <typename T>
void CheckShadeInputs(const ShadeInputs<T>& in, const char* what);
template <typename T>
void CheckShadeGradients(const ShadeInputs<T>& in, const ShadedView<T>& shaded, const Image<T>& grad_rendered,
                         const Image<T>& grad_visibility, const char* what);

}  // namespace satsplat::splat
