#pragma once
// Internal to src/io (model_hdf5.cc, model_ply.cc, model_stream.cc, model_arrays.cc, arrays_hdf5.cc): the
// pieces of the file schemas that more than one format needs, so that each lives once. Callers outside src/io use
// io/model_store.h and io/model_arrays.h. The schemas are documented in docs/formats.md.

#include <Eigen/Core>
#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include "io/hdf5_file.h"
#include "splat/surfels.h"

namespace satsplat::io::schema {

// ---- HDF5 (docs/formats.md, "The model (HDF5, model.h5), format version 1" and "Checkpoint arrays") ----

// Root attributes of every satsplat HDF5 file: the format's name and version.
inline constexpr const char* kFormatAttribute = "format";
inline constexpr const char* kFormatVersionAttribute = "format_version";
// Root attribute of a model file: EPSG code of the tile frame's UTM zone.
inline constexpr const char* kUtmEpsgAttribute = "utm_epsg";
// Group of the free-form string attributes (a model's StoredModel::attributes, a checkpoint's attributes).
inline constexpr const char* kAttributesGroup = "attributes";

// "[2, 3]".
std::string ShapeText(const std::vector<std::int64_t>& dims);

// Checks that `dims`, the shape of dataset `name` of file `file_name`, is [rows, trailing...]; a trailing
// dimension < 0 is any. When *rows < 0 the first dimension is any and is returned through `rows`; otherwise it
// must equal *rows, the length of `rows_from`. FileError naming the file otherwise.
void CheckShape(const std::string& file_name, const std::string& name, const std::vector<std::int64_t>& dims,
                const std::vector<std::int64_t>& trailing, std::int64_t* rows, const std::string& rows_from);

// Reads dataset `name` and checks its shape as CheckShape.
template <typename T>
Hdf5Array<T> ReadShaped(const Hdf5File& file, const std::string& name, const std::vector<std::int64_t>& trailing,
                        std::int64_t* rows, const std::string& rows_from) {
  Hdf5Array<T> a = file.ReadDataset<T>(name);
  CheckShape(file.name(), name, a.dims, trailing, rows, rows_from);
  return a;
}

// FileError unless the root attributes name `format` at exactly `version`.
void CheckFormat(const Hdf5File& file, const std::string& format, int version);

// The string attributes of `group` (created), and back (empty when the group is missing).
void WriteStringMap(Hdf5File& file, const std::string& group, const std::map<std::string, std::string>& values);
std::map<std::string, std::string> ReadStringMap(const Hdf5File& file, const std::string& group);

// The root attributes of a model file (format, version, UTM zone) and its frame dataset.
void WriteModelHead(Hdf5File& file, int utm_epsg, const Eigen::Vector3d& origin_utm_h);

// ---- PLY (docs/formats.md, "The surfels as PLY (model.ply), for Gaussian-splatting viewers") ----

// Albedo channels that the 3DGS layout carries as f_dc_0..2; the PLY needs at least these.
inline constexpr int kPlyColourChannels = 3;

// The header of a PLY of `count` vertices with `channels` feature channels in the given frame.
std::string PlyHeader(std::int64_t count, int channels, int utm_epsg, const Eigen::Vector3d& origin);
// Appends the vertices of `s` to `bytes` in the layout of PlyHeader.
void AppendPlyRows(const splat::Surfels<float>& s, std::string* bytes);
// FileError naming `name` when `s` is inconsistent or has fewer than kPlyColourChannels channels.
void CheckPlySurfels(const std::string& name, const splat::Surfels<float>& s);

}  // namespace satsplat::io::schema
