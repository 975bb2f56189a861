// The streamed model writer (docs/formats.md, "The mosaic (OUT/mosaic/)"): the HDF5 model and the PLY of a
// city-scale merge, appended piece by piece in the schemas of model_hdf5.cc and model_ply.cc.

#include "io/hdf5_file.h"
#include "io/model_arrays.h"
#include "io/model_schema.h"
#include "io/model_store.h"
#include "util/atomic_file.h"
#include "util/error.h"

namespace satsplat::io {
namespace fs = std::filesystem;

ModelStreamWriter::ModelStreamWriter(const fs::path& h5, const fs::path& ply, int utm_epsg,
                                     const Eigen::Vector3d& origin_utm_h, std::int64_t total, int channels,
                                     const std::map<std::string, std::string>& attributes)
    : h5_(h5), ply_(ply), h5_tmp_(TemporaryPathFor(h5)), total_(total), channels_(channels) {
  SATSPLAT_CHECK(total >= 0 && channels >= schema::kPlyColourChannels,
                 "{}: bad stream of {} surfels with {} channels", h5.string(), total, channels);
  file_ = std::make_unique<Hdf5File>(Hdf5File::Create(h5_tmp_, h5.string()));
  schema::WriteModelHead(*file_, utm_epsg, origin_utm_h);
  file_->CreateDataset<float>(kMeansDataset, {total, 3});
  file_->CreateDataset<float>(kQuatsDataset, {total, 4});
  file_->CreateDataset<float>(kLogScalesDataset, {total, 2});
  file_->CreateDataset<float>(kOpacityLogitsDataset, {total});
  file_->CreateDataset<float>(kFeaturesDataset, {total, channels});
  // A merged model has no training images of its own (each tile's radiometry stays in the tile's model).
  file_->WriteStrings(kImageNamesDataset, {});
  const ArraysByName<double> no_images = FlattenImageParameters({}, {});
  for (const char* dataset : kImageParameterDatasets) file_->WriteDataset(dataset, no_images.at(dataset));
  schema::WriteStringMap(*file_, schema::kAttributesGroup, attributes);
  if (!ply_.empty()) {
    ply_tmp_ = TemporaryPathFor(ply_);
    ply_out_.open(ply_tmp_, std::ios::binary | std::ios::trunc);
    if (!ply_out_) FailFile(ply_.string(), "cannot create the PLY");
    ply_out_ << schema::PlyHeader(total, channels, utm_epsg, origin_utm_h);
  }
}

ModelStreamWriter::~ModelStreamWriter() {
  if (committed_) return;
  file_.reset();
  if (ply_out_.is_open()) ply_out_.close();
  std::error_code ec;
  fs::remove(h5_tmp_, ec);
  if (!ply_tmp_.empty()) fs::remove(ply_tmp_, ec);
}

void ModelStreamWriter::Append(const splat::Surfels<float>& s) {
  SATSPLAT_CHECK(!committed_, "{}: append after commit", h5_.string());
  if (s.size() == 0) return;
  if (s.channels() != channels_) {
    FailFile(h5_.string(), "surfels with {} feature channels appended to a model of {}", s.channels(), channels_);
  }
  if (written_ + s.size() > total_) FailFile(h5_.string(), "more than the {} surfels announced", total_);
  schema::CheckPlySurfels(h5_.string(), s);
  const ArraysByName<float> arrays = FlattenSurfels<float>(s);
  for (const char* dataset : kSurfelDatasets) file_->WriteRows(dataset, written_, arrays.at(dataset).values);
  if (ply_out_.is_open()) {
    std::string bytes;
    schema::AppendPlyRows(s, &bytes);
    ply_out_.write(bytes.data(), std::streamsize(bytes.size()));
    if (!ply_out_) FailFile(ply_.string(), "cannot write the PLY (disk full?)");
  }
  written_ += s.size();
}

void ModelStreamWriter::Commit() {
  SATSPLAT_CHECK(!committed_, "{}: committed twice", h5_.string());
  if (written_ != total_) FailFile(h5_.string(), "{} surfels written of the {} announced", written_, total_);
  file_->Close();
  file_.reset();
  if (ply_out_.is_open()) {
    ply_out_.flush();
    if (!ply_out_) FailFile(ply_.string(), "cannot write the PLY (disk full?)");
    ply_out_.close();
    fs::rename(ply_tmp_, ply_);
  }
  fs::rename(h5_tmp_, h5_);
  committed_ = true;
}

}  // namespace satsplat::io
