#pragma once
// The arrays of a model by dataset name: the names of the model schema (docs/formats.md, "The model (HDF5,
// model.h5), format version 1") and the one flattener of surfels and of per-image parameters into row-major
// arrays and back. The HDF5 model files and the checkpoint (docs/formats.md, "Checkpoint") both store their
// model through these functions, under these names.

#include <Eigen/Core>
#include <array>
#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include "io/hdf5_file.h"
#include "splat/image_formation.h"
#include "splat/surfels.h"

namespace satsplat::io {

// The frame: (E0, N0, h0) of the tile frame, float64 (3).
inline constexpr const char* kOriginDataset = "frame/origin_utm_h";

// Surfel datasets, N rows each: centres (N, 3), quaternions (N, 4), log scales (N, 2), opacity logits (N),
// features (N, C).
inline constexpr const char* kMeansDataset = "surfels/means_in_tile";
inline constexpr const char* kQuatsDataset = "surfels/quats";
inline constexpr const char* kLogScalesDataset = "surfels/log_scales";
inline constexpr const char* kOpacityLogitsDataset = "surfels/opacity_logits";
inline constexpr const char* kFeaturesDataset = "surfels/features";
// The surfel datasets in schema order (the order writers create them in).
inline constexpr std::array<const char*, 5> kSurfelDatasets = {kMeansDataset, kQuatsDataset, kLogScalesDataset,
                                                               kOpacityLogitsDataset, kFeaturesDataset};

// Per-image datasets, M rows each: names (M) and the parameters the flattener handles, gain (M, 3, 3), bias
// (M, 3), ambient (M, 3) and camera offsets (M, 2), all float64.
inline constexpr const char* kImageNamesDataset = "images/names";
inline constexpr const char* kGainDataset = "images/radiometry/gain";
inline constexpr const char* kBiasDataset = "images/radiometry/bias";
inline constexpr const char* kAmbientDataset = "images/radiometry/ambient";
inline constexpr const char* kCameraOffsetsDataset = "images/camera_offsets_px";
// The per-image parameter datasets in schema order.
inline constexpr std::array<const char*, 4> kImageParameterDatasets = {kGainDataset, kBiasDataset, kAmbientDataset,
                                                                       kCameraOffsetsDataset};

// Arrays (row-major values with their dimensions) by dataset name.
template <typename T>
using ArraysByName = std::map<std::string, Hdf5Array<T>>;

// The surfels as the five arrays of kSurfelDatasets, values converted to T: float for the model files (float32
// datasets), double for the checkpoint (float64 arrays); both hold every float exactly.
template <typename T>
ArraysByName<T> FlattenSurfels(const splat::Surfels<float>& surfels);
// The inverse. FileError naming `file_name` when an array is missing ("no array 'surfels/quats'"), has another
// number of dimensions or trailing shape, or has another number of rows than the centres ("inconsistent
// lengths: dataset 'surfels/quats' has 1 rows but 'surfels/means_in_tile' has 2").
template <typename T>
splat::Surfels<float> UnflattenSurfels(const ArraysByName<T>& arrays, const std::string& file_name);

// The per-image radiometry (gain 3x3 row-major, bias 3, ambient 3) and camera offsets (col, row) as the four
// float64 arrays of kImageParameterDatasets, one row per image. satsplat::Error when `radiometry` and
// `camera_offsets_px` differ in length.
ArraysByName<double> FlattenImageParameters(const std::vector<splat::Radiometry>& radiometry,
                                            const std::vector<Eigen::Vector2d>& camera_offsets_px);
// The inverse: fills `radiometry` and `camera_offsets_px` with one entry per row of the gain array. FileError
// naming `file_name` as UnflattenSurfels, the rows counted against the gain's.
void UnflattenImageParameters(const ArraysByName<double>& arrays, const std::string& file_name,
                              std::vector<splat::Radiometry>* radiometry,
                              std::vector<Eigen::Vector2d>* camera_offsets_px);

}  // namespace satsplat::io
