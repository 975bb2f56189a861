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
};

RenderedView RenderView(const Scene& scene, const DatedSurface& surface, const SatelliteCamera& cam,
                        const ViewConditions& cond);

// Albedo of the surface point `hit` (walls: the building's wall colour with window rows) for a date.
Eigen::Vector3f SurfaceAlbedo(const Scene& scene, const DatedSurface& surface, const Heightfield::Hit& hit,
                              double winter);

}  // namespace satsplat::synth
