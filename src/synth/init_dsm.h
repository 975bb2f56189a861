#pragma once
// A photogrammetry-like DSM derived from the truth, standing in for the stereo initialisation until it exists:
// rounded building edges, smeared facades with occluded strips beside tall structures, weak trees, correlated
// and white noise, holes, and small horizontal and vertical biases.

#include <cstdint>
#include <vector>

#include "io/raster.h"

namespace satsplat::synth {

struct InitDsmOptions {
  double edge_blur_px = 1.5;         // Gaussian sigma rounding building edges (stereo matching windows)
  double smear_slope = 1.0;          // metres of height lost per metre away from a facade, along the smear
  double smear_length_m = 6.0;       // how far facades smear into the occluded side
  double smear_azimuth_deg = 200.0;  // the side the smear extends towards (clockwise from north)
  double tree_shrink = 0.8;          // canopies come out lower and rounder (trees match poorly)
  double noise_correlated_m = 0.5;   // std of spatially correlated noise (sigma 3 px)
  double noise_white_m = 0.2;
  double hole_fraction = 0.05;  // area left as nodata in blobs
  double bias_z_m = 0.4;        // vertical bias
  double bias_xy_px = 0.5;      // horizontal shift (east and south), in pixels
};

inline constexpr float kDsmNodata = -9999.0f;

// Separable Gaussian blur of one band of width x height (edges clamped); sigma <= 0 returns the input.
std::vector<float> BlurBand(const std::vector<float>& in, int width, int height, double sigma);

// truth: one band, no nodata; cls: LAS classes on the same grid (or empty to skip class-specific effects).
io::Image DegradeDsm(const io::Image& truth, const io::Image& cls, double gsd_m, std::uint64_t seed,
                     const InitDsmOptions& options = {});

}  // namespace satsplat::synth
