#pragma once
// The model store: a trained (or initial) surfel model with its frame and per-image parameters in HDF5, the
// surfels alone as a PLY for common Gaussian-splatting viewers, and generic named arrays for checkpoints. The
// schema of both files is documented in docs/formats.md; keep the two in step and bump kModelFormatVersion when
// a reader of the previous version could misread a new file.
//
// One source file per format: model_hdf5.cc (WriteModelHdf5, ReadModelHdf5, ReadModelPositionsHdf5),
// model_ply.cc (WriteModelPly, ReadModelPly), model_stream.cc (ModelStreamWriter), arrays_hdf5.cc
// (WriteArraysHdf5, ReadArraysHdf5). The dataset names and the flattener of surfels and per-image parameters
// that they share with the checkpoint are in io/model_arrays.h.

#include <Eigen/Core>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "io/hdf5_file.h"
#include "io/model_arrays.h"
#include "splat/image_formation.h"
#include "splat/surfels.h"

namespace satsplat::io {

// Version of the HDF5 model schema (root attribute "format_version"); readers accept exactly this version.
inline constexpr int kModelFormatVersion = 1;
// Root attribute "format" of a model file, and of a checkpoint-arrays file.
inline constexpr const char* kModelFormatName = "satsplat-model";
inline constexpr const char* kArraysFormatName = "satsplat-arrays";
// Version of the arrays schema (root attribute "format_version" of WriteArraysHdf5 files).
inline constexpr int kArraysFormatVersion = 1;

// SH degree-0 constant Y_0^0 = 1 / (2 sqrt(pi)): 3DGS viewers show colour = 0.5 + kShC0 * f_dc.
inline constexpr double kShC0 = 0.28209479177387814;
// The PLY's third (normal) axis: 3DGS viewers need three scales, a surfel has two; the third is this fraction of
// the smaller in-plane scale, so that 3DGS viewers show a flat disc whatever the scene's units (log scale_2 =
// log min(s_u, s_v) + log(kPlyThinAxisRatio)). 2DGS viewers read scale_0 and scale_1 only.
inline constexpr double kPlyThinAxisRatio = 1e-3;

struct StoredModel {
  int utm_epsg = 0;                                        // the tile frame's zone (EPSG 326zz / 327zz)
  Eigen::Vector3d origin_utm_h = Eigen::Vector3d::Zero();  // (E0, N0, h0) of the tile frame, metres
  splat::Surfels<float> surfels;                           // features: channels 0..2 = albedo RGB, any extra after
  std::vector<std::string> image_names;                    // per training image
  std::vector<splat::Radiometry> radiometry;               // per image (gain 3x3, bias 3, ambient 3)
  std::vector<Eigen::Vector2d> camera_offsets_px;          // per image 2D translation of b, pixels
  std::map<std::string, std::string> attributes;           // free-form (satsplat version, iteration, config TOML)
};

// Writes the model atomically (temporary file beside `path`, then rename). Throws FileError naming `path` when
// the per-image arrays disagree in length, the surfels are inconsistent or the file cannot be written.
void WriteModelHdf5(const std::filesystem::path& path, const StoredModel& model);
// FileError when the file is missing, not HDF5, of another format or version, lacks a dataset, or its arrays
// disagree in length or shape.
StoredModel ReadModelHdf5(const std::filesystem::path& path);

// The frame, the feature channels and the surfel centres of a model file without the other arrays: what a
// merge needs to decide which surfels it keeps (about a fifth of the file's surfel data with 3 channels).
// FileError as ReadModelHdf5 for the parts it reads.
struct StoredPositions {
  int utm_epsg = 0;
  Eigen::Vector3d origin_utm_h = Eigen::Vector3d::Zero();
  int channels = 0;
  splat::RowsOf<float, 3> means_in_tile;
};
StoredPositions ReadModelPositionsHdf5(const std::filesystem::path& path);

// Writes the surfels as a binary_little_endian PLY in the 3DGS layout (docs/formats.md), atomically. Needs at
// least 3 feature channels (albedo RGB); extra channels follow as "satsplat_feature_<c>" properties.
void WriteModelPly(const std::filesystem::path& path, const StoredModel& model);
// Reads a binary_little_endian PLY with (at least) the 3DGS properties; reads what WriteModelPly writes
// (quaternions as stored, log scales 0 and 1, albedo from f_dc, extra channels). FileError on a bad header,
// a missing property or a short file.
splat::Surfels<float> ReadModelPly(const std::filesystem::path& path);

// Writes a model of `total` surfels piece by piece, for city-scale merges that need not fit in memory: the HDF5
// model (the schema of WriteModelHdf5, with no per-image arrays) and, when `ply` is not empty, the PLY. Both
// appear under their names only at Commit(), which fails unless exactly `total` surfels were appended; a writer
// destroyed before Commit() removes its temporary files.
class ModelStreamWriter {
 public:
  ModelStreamWriter(const std::filesystem::path& h5, const std::filesystem::path& ply, int utm_epsg,
                    const Eigen::Vector3d& origin_utm_h, std::int64_t total, int channels,
                    const std::map<std::string, std::string>& attributes);
  ~ModelStreamWriter();
  ModelStreamWriter(const ModelStreamWriter&) = delete;
  ModelStreamWriter& operator=(const ModelStreamWriter&) = delete;

  // Surfels in the frame given to the constructor.
  void Append(const splat::Surfels<float>& surfels);
  std::int64_t written() const { return written_; }
  void Commit();

 private:
  std::filesystem::path h5_, ply_, h5_tmp_, ply_tmp_;
  std::int64_t total_, written_ = 0;
  int channels_;
  std::unique_ptr<Hdf5File> file_;
  std::ofstream ply_out_;
  bool committed_ = false;
};

// Generic arrays for checkpoints (optimiser moments etc.): name -> (dims, values as double). Names may contain
// '/' (they become HDF5 groups below "arrays/"); values are stored as float64, so any float or double round
// trips exactly. An array is {dims, values}, the layout of an HDF5 dataset read as double (io/hdf5_file.h).
using NamedArray = Hdf5Array<double>;
void WriteArraysHdf5(const std::filesystem::path& path, const std::map<std::string, NamedArray>& arrays,
                     const std::map<std::string, std::string>& attributes);  // atomic
void ReadArraysHdf5(const std::filesystem::path& path, std::map<std::string, NamedArray>* arrays,
                    std::map<std::string, std::string>* attributes);

}  // namespace satsplat::io
