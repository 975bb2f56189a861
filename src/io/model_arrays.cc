#include "io/model_arrays.h"

#include "io/model_schema.h"
#include "util/error.h"

namespace satsplat::io {
namespace {

// The row-major values of `m` as T, with dimensions `dims` (whose product is m.size()).
template <typename T, typename Matrix>
Hdf5Array<T> RowMajorArray(const Matrix& m, std::vector<std::int64_t> dims) {
  Hdf5Array<T> a{std::move(dims), std::vector<T>(static_cast<std::size_t>(m.size()))};
  for (Eigen::Index r = 0; r < m.rows(); ++r)
    for (Eigen::Index c = 0; c < m.cols(); ++c)
      a.values[static_cast<std::size_t>(r * m.cols() + c)] = static_cast<T>(m(r, c));
  return a;
}

// Fills `m` (already of the array's size) from the row-major values of `a`.
template <typename T, typename Matrix>
void FillRowMajor(const Hdf5Array<T>& a, Matrix* m) {
  for (Eigen::Index r = 0; r < m->rows(); ++r)
    for (Eigen::Index c = 0; c < m->cols(); ++c)
      (*m)(r, c) = static_cast<typename Matrix::Scalar>(a.values[static_cast<std::size_t>(r * m->cols() + c)]);
}

// Array `name` of `arrays`, whose values must fill its dimensions; FileError naming `file_name` otherwise.
template <typename T>
const Hdf5Array<T>& Need(const ArraysByName<T>& arrays, const char* name, const std::string& file_name) {
  const auto it = arrays.find(name);
  if (it == arrays.end()) FailFile(file_name, "no array '{}'", name);
  std::int64_t count = 1;
  for (const std::int64_t d : it->second.dims) count *= d;
  if (count != static_cast<std::int64_t>(it->second.values.size())) {
    FailFile(file_name, "array '{}' has {} values for dimensions {}", name, it->second.values.size(),
             schema::ShapeText(it->second.dims));
  }
  return it->second;
}

}  // namespace

template <typename T>
ArraysByName<T> FlattenSurfels(const splat::Surfels<float>& s) {
  const std::int64_t n = s.size();
  ArraysByName<T> out;
  out[kMeansDataset] = RowMajorArray<T>(s.means_in_tile, {n, 3});
  out[kQuatsDataset] = RowMajorArray<T>(s.quats, {n, 4});
  out[kLogScalesDataset] = RowMajorArray<T>(s.log_scales, {n, 2});
  out[kOpacityLogitsDataset] = RowMajorArray<T>(s.opacity_logits, {n});
  out[kFeaturesDataset] = RowMajorArray<T>(s.features, {n, std::int64_t{s.channels()}});
  return out;
}

template <typename T>
splat::Surfels<float> UnflattenSurfels(const ArraysByName<T>& arrays, const std::string& file_name) {
  std::int64_t n = -1;
  const Hdf5Array<T>& means = Need(arrays, kMeansDataset, file_name);
  schema::CheckShape(file_name, kMeansDataset, means.dims, {3}, &n, kMeansDataset);
  const Hdf5Array<T>& quats = Need(arrays, kQuatsDataset, file_name);
  schema::CheckShape(file_name, kQuatsDataset, quats.dims, {4}, &n, kMeansDataset);
  const Hdf5Array<T>& log_scales = Need(arrays, kLogScalesDataset, file_name);
  schema::CheckShape(file_name, kLogScalesDataset, log_scales.dims, {2}, &n, kMeansDataset);
  const Hdf5Array<T>& logits = Need(arrays, kOpacityLogitsDataset, file_name);
  schema::CheckShape(file_name, kOpacityLogitsDataset, logits.dims, {}, &n, kMeansDataset);
  const Hdf5Array<T>& features = Need(arrays, kFeaturesDataset, file_name);
  const std::int64_t channels = features.dims.size() == 2 ? features.dims[1] : -1;
  schema::CheckShape(file_name, kFeaturesDataset, features.dims, {channels}, &n, kMeansDataset);

  splat::Surfels<float> s(static_cast<int>(n), static_cast<int>(channels));
  FillRowMajor(means, &s.means_in_tile);
  FillRowMajor(quats, &s.quats);
  FillRowMajor(log_scales, &s.log_scales);
  FillRowMajor(logits, &s.opacity_logits);
  FillRowMajor(features, &s.features);
  return s;
}

template ArraysByName<float> FlattenSurfels<float>(const splat::Surfels<float>&);
template ArraysByName<double> FlattenSurfels<double>(const splat::Surfels<float>&);
template splat::Surfels<float> UnflattenSurfels<float>(const ArraysByName<float>&, const std::string&);
template splat::Surfels<float> UnflattenSurfels<double>(const ArraysByName<double>&, const std::string&);

ArraysByName<double> FlattenImageParameters(const std::vector<splat::Radiometry>& radiometry,
                                            const std::vector<Eigen::Vector2d>& camera_offsets_px) {
  SATSPLAT_CHECK(radiometry.size() == camera_offsets_px.size(), "{} radiometries but {} camera offsets",
                 radiometry.size(), camera_offsets_px.size());
  const auto m = static_cast<std::int64_t>(radiometry.size());
  Hdf5Array<double> gain{{m, 3, 3}, {}}, bias{{m, 3}, {}}, ambient{{m, 3}, {}}, offsets{{m, 2}, {}};
  for (std::size_t i = 0; i < radiometry.size(); ++i) {
    const splat::Radiometry& r = radiometry[i];
    for (int a = 0; a < 3; ++a)
      for (int b = 0; b < 3; ++b) gain.values.push_back(r.gain(a, b));
    for (int a = 0; a < 3; ++a) bias.values.push_back(r.bias(a));
    for (int a = 0; a < 3; ++a) ambient.values.push_back(r.ambient(a));
    offsets.values.push_back(camera_offsets_px[i].x());
    offsets.values.push_back(camera_offsets_px[i].y());
  }
  ArraysByName<double> out;
  out[kGainDataset] = std::move(gain);
  out[kBiasDataset] = std::move(bias);
  out[kAmbientDataset] = std::move(ambient);
  out[kCameraOffsetsDataset] = std::move(offsets);
  return out;
}

void UnflattenImageParameters(const ArraysByName<double>& arrays, const std::string& file_name,
                              std::vector<splat::Radiometry>* radiometry,
                              std::vector<Eigen::Vector2d>* camera_offsets_px) {
  std::int64_t m = -1;
  const Hdf5Array<double>& gain = Need(arrays, kGainDataset, file_name);
  schema::CheckShape(file_name, kGainDataset, gain.dims, {3, 3}, &m, kGainDataset);
  const Hdf5Array<double>& bias = Need(arrays, kBiasDataset, file_name);
  schema::CheckShape(file_name, kBiasDataset, bias.dims, {3}, &m, kGainDataset);
  const Hdf5Array<double>& ambient = Need(arrays, kAmbientDataset, file_name);
  schema::CheckShape(file_name, kAmbientDataset, ambient.dims, {3}, &m, kGainDataset);
  const Hdf5Array<double>& offsets = Need(arrays, kCameraOffsetsDataset, file_name);
  schema::CheckShape(file_name, kCameraOffsetsDataset, offsets.dims, {2}, &m, kGainDataset);

  radiometry->assign(static_cast<std::size_t>(m), splat::Radiometry{});
  camera_offsets_px->assign(static_cast<std::size_t>(m), Eigen::Vector2d::Zero());
  for (std::size_t i = 0; i < static_cast<std::size_t>(m); ++i) {
    splat::Radiometry& r = (*radiometry)[i];
    for (int a = 0; a < 3; ++a)
      for (int b = 0; b < 3; ++b) r.gain(a, b) = gain.values[i * 9 + static_cast<std::size_t>(a * 3 + b)];
    for (int a = 0; a < 3; ++a) r.bias(a) = bias.values[i * 3 + static_cast<std::size_t>(a)];
    for (int a = 0; a < 3; ++a) r.ambient(a) = ambient.values[i * 3 + static_cast<std::size_t>(a)];
    (*camera_offsets_px)[i] = Eigen::Vector2d(offsets.values[i * 2], offsets.values[i * 2 + 1]);
  }
}

}  // namespace satsplat::io
