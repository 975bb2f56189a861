// The HDF5 model (docs/formats.md, "The model (HDF5, model.h5), format version 1"): WriteModelHdf5,
// ReadModelHdf5 and the merge's partial read ReadModelPositionsHdf5.

#include "io/hdf5_file.h"
#include "io/model_arrays.h"
#include "io/model_schema.h"
#include "io/model_store.h"
#include "util/atomic_file.h"
#include "util/error.h"

namespace satsplat::io {
namespace fs = std::filesystem;

void WriteModelHdf5(const fs::path& path, const StoredModel& model) {
  const std::string name = path.string();
  try {
    model.surfels.Check();
  } catch (const std::invalid_argument& e) {
    FailFile(name, "cannot write the model: {}", e.what());
  }
  const std::size_t m = model.image_names.size();
  if (model.radiometry.size() != m || model.camera_offsets_px.size() != m) {
    FailFile(name, "cannot write the model: {} image names, {} radiometries, {} camera offsets", m,
             model.radiometry.size(), model.camera_offsets_px.size());
  }
  WriteAtomically(path, [&](const fs::path& tmp) {
    Hdf5File file = Hdf5File::Create(tmp, name);
    schema::WriteModelHead(file, model.utm_epsg, model.origin_utm_h);
    const ArraysByName<float> surfels = FlattenSurfels<float>(model.surfels);
    for (const char* dataset : kSurfelDatasets) file.WriteDataset(dataset, surfels.at(dataset));
    file.WriteStrings(kImageNamesDataset, model.image_names);
    const ArraysByName<double> images = FlattenImageParameters(model.radiometry, model.camera_offsets_px);
    for (const char* dataset : kImageParameterDatasets) file.WriteDataset(dataset, images.at(dataset));
    schema::WriteStringMap(file, schema::kAttributesGroup, model.attributes);
    file.Close();
  });
}

namespace {

// The format check, the frame and the surfel centres: the part of a model file that both readers need.
struct ModelHead {
  int utm_epsg = 0;
  Eigen::Vector3d origin_utm_h = Eigen::Vector3d::Zero();
  Hdf5Array<float> means;  // (n, 3)
  std::int64_t n = -1;
};

ModelHead ReadModelHead(const Hdf5File& file) {
  schema::CheckFormat(file, kModelFormatName, kModelFormatVersion);
  ModelHead head;
  head.utm_epsg = static_cast<int>(file.ReadInt64Attribute("/", schema::kUtmEpsgAttribute));
  std::int64_t one = 3;
  const std::vector<double> origin =
      schema::ReadShaped<double>(file, kOriginDataset, {}, &one, "(x, y, z)").values;
  head.origin_utm_h = Eigen::Vector3d(origin[0], origin[1], origin[2]);
  head.means = schema::ReadShaped<float>(file, kMeansDataset, {3}, &head.n, kMeansDataset);
  return head;
}

}  // namespace

StoredPositions ReadModelPositionsHdf5(const fs::path& path) {
  const Hdf5File file = Hdf5File::OpenReadOnly(path);
  ModelHead head = ReadModelHead(file);
  StoredPositions out;
  out.utm_epsg = head.utm_epsg;
  out.origin_utm_h = head.origin_utm_h;
  const std::vector<std::int64_t> dims = file.DatasetDims(kFeaturesDataset);
  if (dims.size() != 2) FailFile(file.name(), "dataset '{}' has no channel dimension", kFeaturesDataset);
  if (dims[0] != head.n) {
    FailFile(file.name(), "inconsistent lengths: dataset '{}' has {} rows but '{}' has {}", kFeaturesDataset,
             dims[0], kMeansDataset, head.n);
  }
  out.channels = static_cast<int>(dims[1]);
  out.means_in_tile = Eigen::Map<const splat::RowsOf<float, 3>>(head.means.values.data(), head.n, 3);
  if (!out.means_in_tile.allFinite()) FailFile(file.name(), "the surfel centres hold non-finite values");
  return out;
}

StoredModel ReadModelHdf5(const fs::path& path) {
  const Hdf5File file = Hdf5File::OpenReadOnly(path);
  ModelHead head = ReadModelHead(file);
  StoredModel model;
  model.utm_epsg = head.utm_epsg;
  model.origin_utm_h = head.origin_utm_h;
  // Each dataset is checked as it is read (the first problem found is the one reported), then unflattened.
  std::int64_t n = head.n;
  ArraysByName<float> surfels;
  surfels[kMeansDataset] = std::move(head.means);
  surfels[kQuatsDataset] = schema::ReadShaped<float>(file, kQuatsDataset, {4}, &n, kMeansDataset);
  surfels[kLogScalesDataset] = schema::ReadShaped<float>(file, kLogScalesDataset, {2}, &n, kMeansDataset);
  surfels[kOpacityLogitsDataset] = schema::ReadShaped<float>(file, kOpacityLogitsDataset, {}, &n, kMeansDataset);
  const std::vector<std::int64_t> feature_dims = file.DatasetDims(kFeaturesDataset);
  const std::int64_t channels = feature_dims.size() == 2 ? feature_dims[1] : -1;
  surfels[kFeaturesDataset] = schema::ReadShaped<float>(file, kFeaturesDataset, {channels}, &n, kMeansDataset);
  if (channels < 0) FailFile(file.name(), "dataset '{}' has no channel dimension", kFeaturesDataset);
  model.surfels = UnflattenSurfels(surfels, file.name());
  const splat::Surfels<float>& s = model.surfels;
  if (!(s.means_in_tile.allFinite() && s.quats.allFinite() && s.log_scales.allFinite() &&
        s.opacity_logits.allFinite() && s.features.allFinite())) {
    FailFile(file.name(), "the surfel arrays hold non-finite values");
  }

  model.image_names = file.ReadStrings(kImageNamesDataset);
  std::int64_t m = static_cast<std::int64_t>(model.image_names.size());
  ArraysByName<double> images;
  images[kGainDataset] = schema::ReadShaped<double>(file, kGainDataset, {3, 3}, &m, kImageNamesDataset);
  images[kBiasDataset] = schema::ReadShaped<double>(file, kBiasDataset, {3}, &m, kImageNamesDataset);
  images[kAmbientDataset] = schema::ReadShaped<double>(file, kAmbientDataset, {3}, &m, kImageNamesDataset);
  images[kCameraOffsetsDataset] =
      schema::ReadShaped<double>(file, kCameraOffsetsDataset, {2}, &m, kImageNamesDataset);
  UnflattenImageParameters(images, file.name(), &model.radiometry, &model.camera_offsets_px);
  model.attributes = schema::ReadStringMap(file, schema::kAttributesGroup);
  return model;
}

}  // namespace satsplat::io
