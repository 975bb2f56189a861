#pragma once
// Ray-cast rendering of a scene by a satellite camera: the first surface along each ray, a shadow ray towards
// the sun, and the paper's image formation with the true parameters:
//   DN = 255 (gain . albedo + bias) (lit + ambient (1 - lit)), plus sensor noise, quantised to 8 bits.

#include <Eigen/Core>
#include <cstdint>
#include <vector>

#include "io/raster.h"
#include "synth/camera.h"
#include "synth/scene.h"

namespace satsplat::synth {

struct ViewConditions {
  Eigen::Vector3d sun_dir_in_tile = Eigen::Vector3d::UnitZ();  // towards the sun
  double ambient = 0.35;                                       // L_a, per date
  Eigen::Vector3d gain = Eigen::Vector3d::Ones();              // per image and channel
  Eigen::Vector3d bias = Eigen::Vector3d::Zero();
  double winter = 0;      // 0 in high summer, 1 in deep winter: vegetation browns
  double noise_dn = 1.0;  // sensor noise standard deviation in digital numbers
  std::uint64_t noise_seed = 0;
  int samples_per_axis = 1;  // n x n rays per pixel
};

// The scene as one date sees it: transient cars stamped on the roads (height and albedo).
struct DatedSurface {
  Heightfield height;
  std::vector<Eigen::Vector3f> albedo;
};
DatedSurface StampCars(const Scene& scene, std::uint64_t seed, double cars_per_hectare);

struct RenderedView {
  io::Image rgb;           // 3 bands, quantised digital numbers 0..255
  std::vector<float> lit;  // per pixel: fraction of its rays whose surface point sees the sun
  // Per pixel: the mean range of its rays' first surface points from the camera centre, less the range of the
  // camera's target point (so that float keeps millimetres); rays that miss the surface end at its lowest level.
  std::vector<float> range_m;
};

RenderedView RenderView(const Scene& scene, const DatedSurface& surface, const SatelliteCamera& cam,
                        const ViewConditions& cond);

// A monocular depth estimate of a view, as a network such as Depth Anything V2 gives it once its disparity is
// inverted (the paper's prior): the true range blurred (the network's receptive field rounds edges), under an
// unknown scale and offset (the Pearson loss does not see them) and a smooth bias across the image (tilt and
// bowl), plus white noise. Amplitudes are fractions of the view's range span (robust: 1 % to 99 %).
inline constexpr double kMonoDepthBlurPx = 1.5;
inline constexpr double kMonoDepthTiltFraction = 0.05;  // per image half-width, in each axis
inline constexpr double kMonoDepthBowlFraction = 0.05;  // at the image corners
inline constexpr double kMonoDepthNoiseFraction = 0.01;
// The unknown scale (log-uniform within these) and offset (uniform within +-, metres) of a network's output.
inline constexpr double kMonoDepthScaleMin = 0.5, kMonoDepthScaleMax = 2.0;
inline constexpr double kMonoDepthOffsetMaxM = 100.0;
struct MonoDepthOptions {
  double blur_px = kMonoDepthBlurPx;
  double tilt_fraction = kMonoDepthTiltFraction;
  double bowl_fraction = kMonoDepthBowlFraction;
  double noise_fraction = kMonoDepthNoiseFraction;
};
// One band, width x height, relative depth (larger = further from the satellite). Deterministic for a seed.
io::Image SimulateMonoDepth(const std::vector<float>& range_m, int width, int height, std::uint64_t seed,
                            const MonoDepthOptions& options = {});

// Albedo of the surface point `hit` (walls: the building's wall colour with window rows) for a date.
Eigen::Vector3f SurfaceAlbedo(const Scene& scene, const DatedSurface& surface, const Heightfield::Hit& hit,
                              double winter);

}  // namespace satsplat::synth
