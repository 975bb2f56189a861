#pragma once
// Satellite image formation with sun shadows and its backward (paper eq. image_formation, section "Shadow
// casting and rendering"; docs/architecture.md, "The forward model (src/splat)"):
//   1. main render: albedo (feature channels 0..2), blended altitude sum w_i z_i (tile-frame z,
//      DepthMeasure::kAltitude) and alpha; A(x) = the altitude of the surface the pixel sees (below);
//   2. sun render of the altitude S on the sun camera (front = nearest the sun), normalised the same way;
//   3. q(x) = sun-camera pixel of the surface point seen at x: the point p with W p + b = x and p.z = A(x), so
//      q = W_sun p + b_sun; D_sun(x) = bilinear sample of S at q (edge-clamped);
//   4. V(x) = exp(-rho max(0, D_sun(x) - A(x)));
//   5. R(x) = (C albedo(x) + c) * (V(x) + (1 - V(x)) L_a).
//
// Sign convention: both D_sun and A are altitudes (metres, up). A pixel is in shadow where the sun sees a surface
// HIGHER than the pixel's own surface along the sun ray through it (D_sun > A). The paper writes
// V = exp(-rho max(0, D_proj - D_sun)) with depths measured away from the sun; with depth = -altitude that is
// D_proj - D_sun = (-A) - (-D_sun) = D_sun - A, the same formula.
//
// A and S are the blended altitudes divided by their alpha, A = sum w_i z_i / (alpha + kAltitudeAlphaEps) (the
// mean altitude of the contributors; ImageFormationOptions::normalise_altitude). The raw blend shrinks towards
// the tile frame's z = 0 wherever alpha < 1, so that the sun and main views, whose alphas differ pixel by pixel,
// disagreed on the altitude of the same opaque-looking roof by (alpha_sun - alpha_main) z and cast speckled
// pseudo-shadows on every partly covered pixel (docs/benchmarks.md, issue 5). 2DGS divides its expected depth by
// the accumulated alpha in the same way. normalise_altitude = false restores the raw blend.

#include <Eigen/Core>

#include "splat/rasterizer.h"

namespace satsplat::splat {

// Shadow density rho of V = exp(-rho max(0, D_sun - A)) (paper section "Shadow casting and rendering"; EOGS;
// docs/architecture.md, "The forward model (src/splat)": rho = 0.4 per metre).
inline constexpr double kShadowDensity = 0.4;
// Shadow bias epsilon of V = exp(-rho max(0, D_sun - A - epsilon)), metres: a receiver counts as shadowed only
// where the sun view's surface is more than epsilon above it (the depth bias of shadow mapping against self-
// shadowing "acne", where the main and sun renders of one surface disagree by a few centimetres). 0: the paper's
// formula (EOGS, SatSplat).
inline constexpr double kShadowBiasM = 0.0;
// Initial ambient light L_a per channel (docs/architecture.md, "The forward model (src/splat)").
inline constexpr double kAmbientInit = 0.5;
// Number of albedo channels the image formation reads (feature channels 0..2, RGB).
inline constexpr int kAlbedoChannels = 3;
// A = sum w_i z_i / (alpha + eps): eps keeps the quotient smooth (and 0, not 0 / 0) where nothing is rendered;
// at alpha = 1 it biases A by 1e-4 of its value (0.1 mm on a 10 m roof, alike in the sun and main views).
inline constexpr double kAltitudeAlphaEps = 1e-4;

// Per-image radiometric correction and ambient light (paper eq. image_formation).
struct Radiometry {
  Eigen::Matrix3d gain = Eigen::Matrix3d::Identity();                 // C
  Eigen::Vector3d bias = Eigen::Vector3d::Zero();                     // c
  Eigen::Vector3d ambient = Eigen::Vector3d::Constant(kAmbientInit);  // L_a
};

struct ImageFormationOptions {
  double shadow_density = kShadowDensity;
  double shadow_bias_m = kShadowBiasM;  // epsilon (see kShadowBiasM)
  bool normalise_altitude = true;       // A, S divided by alpha (see above); false: the raw blended altitudes
  // A = the median contributor's altitude (2DGS's median depth) instead of the blend: a pixel straddling a roof
  // edge and the ground then tests the shadow of one surface, not of a point in the air between them. The
  // default (satsplat's, not the paper's blend): with the blend the shadow term sank the roofs and cost as much
  // DSM accuracy as it gained; with the median the shadows pay (docs/benchmarks.md, "what the shadows do").
  bool median_receiver = true;
  // Diagnostic: false drops the gradient of the shadow term with respect to the receiver's altitude A (the
  // caster's S keeps its gradient). Not a gradient of the forward then: for experiments only.
  bool receiver_gradient = true;
  bool caster_gradient = true;  // diagnostic, likewise: false drops the gradient through the sun render S
  bool deterministic = true;
  // The main render also outputs normals and distortion, and SatelliteView::main_geometry keeps them with the
  // raw altitude blend and alpha, for geometric terms on the same render (one forward and one backward for the
  // image and the regularisers, as 2DGS; optim::GeometryTermsOnOutputs). Their gradients go to the backward's
  // `main_output_grads`.
  bool geometry_outputs = false;
  // The rasterizer both renders run on (RenderOptions::backend; null: the CPU's).
  const RasterBackend* backend = nullptr;
  // Render only the part of the sun image the shading reads (the box of q(x) over the main image and the range
  // of its altitudes; SatelliteView::sun_rendered): the same image formation and gradients, the sun render's
  // cost cut by the share of the sun image outside it (the sun image spans twice the main view's footprint,
  // OptimiseOptions::sun_margin_factor, so that shadows cast from outside the view are in it: most of it lies
  // outside the box). False renders the whole sun image (the reference).
  bool crop_sun_view = true;
};

template <typename T>
struct SatelliteView {
  Image<T> rendered;               // R, 3 x H x W
  Image<T> albedo;                 // 3 x H x W
  Image<T> altitude;               // A, 1 x H x W: blend / alpha, the raw blend or the median (options)
  Image<T> alpha;                  // 1 x H x W
  AffineCamera sun_rendered;       // the sun camera the sun view was rendered on (the crop, see crop_sun_view)
  Image<T> sun_altitude;           // S on sun_rendered's grid (normalised like A)
  Image<T> sun_alpha;              // alpha on sun_rendered's grid
  Image<T> sun_pixel;              // q(x), 2 x H x W (pixel coordinates of sun_rendered)
  Image<T> sun_altitude_at_pixel;  // D_sun, 1 x H x W
  Image<T> visibility;             // V, 1 x H x W
  // With ImageFormationOptions::geometry_outputs: the main render's raw altitude blend (depth), alpha, normal
  // and distortion; otherwise empty.
  RenderOutputs<T> main_geometry;
  RenderState<T> main_state;
  RenderState<T> sun_state;
};

template <typename T>
struct SatelliteViewGrads {
  Surfels<T> surfels;
  Eigen::Matrix3d gain = Eigen::Matrix3d::Zero();
  Eigen::Vector3d bias = Eigen::Vector3d::Zero();
  Eigen::Vector3d ambient = Eigen::Vector3d::Zero();
  Eigen::Vector2d b_main = Eigen::Vector2d::Zero();  // through the main render and q(x)
  Eigen::Vector2d b_sun = Eigen::Vector2d::Zero();   // through the sun render and q(x)
};

// Renders the satellite view. `sun` is the sun camera (splat/sun_camera.h), with its own size.
template <typename T>
SatelliteView<T> RenderSatelliteView(const Surfels<T>& surfels, const AffineCamera& main, const AffineCamera& sun,
                                     const Radiometry& radiometry, const ImageFormationOptions& options);

// Backward for dL/dR (3 x H x W) and optionally dL/dV (1 x H x W, e.g. the shadow entropy loss; empty = zero).
// Gradients are written into `grads`; `stats` (optional) accumulates the main view's densification statistics
// (of the whole loss through the main render, main_output_grads included). `main_output_grads` (optional, with
// geometry_outputs only): gradients on main_geometry's outputs (depth: the raw blend), added to the image
// formation's in the main render's one backward. The sun view is differentiated on the camera the forward
// rendered it on (view.sun_rendered: `sun`, or its crop).
template <typename T>
void RenderSatelliteViewBackward(const Surfels<T>& surfels, const AffineCamera& main, const AffineCamera& sun,
                                 const Radiometry& radiometry, const ImageFormationOptions& options,
                                 const SatelliteView<T>& view, const Image<T>& grad_rendered,
                                 const Image<T>& grad_visibility, SatelliteViewGrads<T>* grads,
                                 DensifyStats* stats = nullptr, const OutputGrads<T>* main_output_grads = nullptr);

// RenderSatelliteViewBackward with grads->surfels added to (sized like `surfels`, else std::invalid_argument): the
// step's one gradient takes both renders' without a sum per render. The other fields of `grads` are written.
template <typename T>
void RenderSatelliteViewBackwardAdd(const Surfels<T>& surfels, const AffineCamera& main, const AffineCamera& sun,
                                    const Radiometry& radiometry, const ImageFormationOptions& options,
                                    const SatelliteView<T>& view, const Image<T>& grad_rendered,
                                    const Image<T>& grad_visibility, SatelliteViewGrads<T>* grads,
                                    DensifyStats* stats = nullptr,
                                    const OutputGrads<T>* main_output_grads = nullptr);

}  // namespace satsplat::splat
