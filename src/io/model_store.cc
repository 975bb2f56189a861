#include "io/model_store.h"

#include <Eigen/Geometry>
#include <bit>
#include <cmath>
#include <cstring>
#include <sstream>

#include "io/hdf5_file.h"
#include "util/atomic_file.h"
#include "util/error.h"

namespace satsplat::io {
namespace fs = std::filesystem;

static_assert(std::endian::native == std::endian::little,
              "the PLY writer copies little-endian floats as they are");

namespace {

// Dataset and attribute names of the model schema (docs/formats.md).
constexpr const char* kMeans = "surfels/means_in_tile";
constexpr const char* kQuats = "surfels/quats";
constexpr const char* kLogScales = "surfels/log_scales";
constexpr const char* kOpacityLogits = "surfels/opacity_logits";
constexpr const char* kFeatures = "surfels/features";
constexpr const char* kOrigin = "frame/origin_utm_h";
constexpr const char* kImageNames = "images/names";
constexpr const char* kGain = "images/radiometry/gain";
constexpr const char* kBias = "images/radiometry/bias";
constexpr const char* kAmbient = "images/radiometry/ambient";
constexpr const char* kCameraOffsets = "images/camera_offsets_px";
constexpr const char* kAttributesGroup = "attributes";
constexpr const char* kArraysGroup = "arrays";

std::string ShapeText(const std::vector<std::int64_t>& dims) {
  std::string s = "[";
  for (std::size_t i = 0; i < dims.size(); ++i) s += (i ? ", " : "") + std::to_string(dims[i]);
  return s + "]";
}

template <typename Matrix>
std::vector<float> RowMajorValues(const Matrix& m) {
  std::vector<float> v(static_cast<std::size_t>(m.size()));
  for (Eigen::Index r = 0; r < m.rows(); ++r)
    for (Eigen::Index c = 0; c < m.cols(); ++c) v[static_cast<std::size_t>(r * m.cols() + c)] = m(r, c);
  return v;
}

void WriteStringMap(Hdf5File& file, const std::string& group, const std::map<std::string, std::string>& values) {
  file.CreateGroup(group);
  for (const auto& [key, value] : values) file.WriteAttribute(group, key, value);
}

std::map<std::string, std::string> ReadStringMap(const Hdf5File& file, const std::string& group) {
  std::map<std::string, std::string> out;
  if (!file.Exists(group)) return out;
  for (const std::string& key : file.AttributeNames(group)) out[key] = file.ReadStringAttribute(group, key);
  return out;
}

void CheckFormat(const Hdf5File& file, const std::string& format, int version) {
  if (!file.HasAttribute("/", "format")) FailFile(file.name(), "not a {} file (no 'format' attribute)", format);
  const std::string found = file.ReadStringAttribute("/", "format");
  if (found != format) FailFile(file.name(), "not a {} file (format '{}')", format, found);
  const std::int64_t found_version = file.ReadInt64Attribute("/", "format_version");
  if (found_version != version) {
    FailFile(file.name(), "{} format version {}, this satsplat reads version {}", format, found_version, version);
  }
}

// Reads a dataset whose shape must be [rows, trailing...]; rows < 0 means "any" (and is returned through it).
template <typename T>
std::vector<T> ReadShaped(const Hdf5File& file, const std::string& name, const std::vector<std::int64_t>& trailing,
                          std::int64_t* rows, const std::string& rows_from) {
  Hdf5Array<T> a = file.ReadDataset<T>(name);
  std::vector<std::int64_t> expected{*rows < 0 ? (a.dims.empty() ? 0 : a.dims[0]) : *rows};
  expected.insert(expected.end(), trailing.begin(), trailing.end());
  if (a.dims.size() != expected.size()) {
    FailFile(file.name(), "dataset '{}' has shape {}, expected {} dimensions", name, ShapeText(a.dims),
             expected.size());
  }
  if (*rows >= 0 && a.dims[0] != *rows) {
    FailFile(file.name(), "inconsistent lengths: dataset '{}' has {} rows but '{}' has {}", name, a.dims[0],
             rows_from, *rows);
  }
  for (std::size_t k = 1; k < expected.size(); ++k) {
    if (trailing[k - 1] >= 0 && a.dims[k] != trailing[k - 1]) {
      FailFile(file.name(), "dataset '{}' has shape {}, expected {}", name, ShapeText(a.dims),
               ShapeText(expected));
    }
  }
  *rows = a.dims[0];
  return std::move(a.values);
}

}  // namespace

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
    file.WriteAttribute("/", "format", kModelFormatName);
    file.WriteAttribute("/", "format_version", std::int64_t{kModelFormatVersion});
    file.WriteAttribute("/", "utm_epsg", std::int64_t{model.utm_epsg});
    file.WriteDataset<double>(kOrigin, {3},
                              {model.origin_utm_h.x(), model.origin_utm_h.y(), model.origin_utm_h.z()});

    const splat::Surfels<float>& s = model.surfels;
    const std::int64_t n = s.size();
    file.WriteDataset(kMeans, {n, 3}, RowMajorValues(s.means_in_tile));
    file.WriteDataset(kQuats, {n, 4}, RowMajorValues(s.quats));
    file.WriteDataset(kLogScales, {n, 2}, RowMajorValues(s.log_scales));
    file.WriteDataset(kOpacityLogits, {n}, RowMajorValues(s.opacity_logits));
    file.WriteDataset(kFeatures, {n, std::int64_t{s.channels()}}, RowMajorValues(s.features));

    const auto mi = static_cast<std::int64_t>(m);
    std::vector<double> gain, bias, ambient, offsets;
    for (std::size_t i = 0; i < m; ++i) {
      const splat::Radiometry& r = model.radiometry[i];
      for (int a = 0; a < 3; ++a)
        for (int b = 0; b < 3; ++b) gain.push_back(r.gain(a, b));
      for (int a = 0; a < 3; ++a) bias.push_back(r.bias(a));
      for (int a = 0; a < 3; ++a) ambient.push_back(r.ambient(a));
      offsets.push_back(model.camera_offsets_px[i].x());
      offsets.push_back(model.camera_offsets_px[i].y());
    }
    file.WriteStrings(kImageNames, model.image_names);
    file.WriteDataset(kGain, {mi, 3, 3}, gain);
    file.WriteDataset(kBias, {mi, 3}, bias);
    file.WriteDataset(kAmbient, {mi, 3}, ambient);
    file.WriteDataset(kCameraOffsets, {mi, 2}, offsets);
    WriteStringMap(file, kAttributesGroup, model.attributes);
    file.Close();
  });
}

namespace {

// The format check, the frame and the surfel centres: the part of a model file that both readers need.
struct ModelHead {
  int utm_epsg = 0;
  Eigen::Vector3d origin_utm_h = Eigen::Vector3d::Zero();
  std::vector<float> means;  // n x 3, row-major
  std::int64_t n = -1;
};

ModelHead ReadModelHead(const Hdf5File& file) {
  CheckFormat(file, kModelFormatName, kModelFormatVersion);
  ModelHead head;
  head.utm_epsg = static_cast<int>(file.ReadInt64Attribute("/", "utm_epsg"));
  std::int64_t one = 3;
  const std::vector<double> origin = ReadShaped<double>(file, kOrigin, {}, &one, "(x, y, z)");
  head.origin_utm_h = Eigen::Vector3d(origin[0], origin[1], origin[2]);
  head.means = ReadShaped<float>(file, kMeans, {3}, &head.n, kMeans);
  return head;
}

}  // namespace

StoredPositions ReadModelPositionsHdf5(const fs::path& path) {
  const Hdf5File file = Hdf5File::OpenReadOnly(path);
  ModelHead head = ReadModelHead(file);
  StoredPositions out;
  out.utm_epsg = head.utm_epsg;
  out.origin_utm_h = head.origin_utm_h;
  const std::vector<std::int64_t> dims = file.DatasetDims(kFeatures);
  if (dims.size() != 2) FailFile(file.name(), "dataset '{}' has no channel dimension", kFeatures);
  if (dims[0] != head.n) {
    FailFile(file.name(), "inconsistent lengths: dataset '{}' has {} rows but '{}' has {}", kFeatures, dims[0],
             kMeans, head.n);
  }
  out.channels = static_cast<int>(dims[1]);
  out.means_in_tile = Eigen::Map<const splat::RowsOf<float, 3>>(head.means.data(), head.n, 3);
  if (!out.means_in_tile.allFinite()) FailFile(file.name(), "the surfel centres hold non-finite values");
  return out;
}

StoredModel ReadModelHdf5(const fs::path& path) {
  const Hdf5File file = Hdf5File::OpenReadOnly(path);
  ModelHead head = ReadModelHead(file);
  StoredModel model;
  model.utm_epsg = head.utm_epsg;
  model.origin_utm_h = head.origin_utm_h;
  std::int64_t n = head.n;
  const std::vector<float>& means = head.means;
  const std::vector<float> quats = ReadShaped<float>(file, kQuats, {4}, &n, kMeans);
  const std::vector<float> log_scales = ReadShaped<float>(file, kLogScales, {2}, &n, kMeans);
  const std::vector<float> logits = ReadShaped<float>(file, kOpacityLogits, {}, &n, kMeans);
  const std::int64_t channels = file.DatasetDims(kFeatures).size() == 2 ? file.DatasetDims(kFeatures)[1] : -1;
  const std::vector<float> features = ReadShaped<float>(file, kFeatures, {channels}, &n, kMeans);
  if (channels < 0) FailFile(file.name(), "dataset '{}' has no channel dimension", kFeatures);

  splat::Surfels<float>& s = model.surfels;
  s.Resize(static_cast<int>(n), static_cast<int>(channels));
  for (std::int64_t i = 0; i < n; ++i) {
    for (int k = 0; k < 3; ++k) s.means_in_tile(i, k) = means[static_cast<std::size_t>(i * 3 + k)];
    for (int k = 0; k < 4; ++k) s.quats(i, k) = quats[static_cast<std::size_t>(i * 4 + k)];
    for (int k = 0; k < 2; ++k) s.log_scales(i, k) = log_scales[static_cast<std::size_t>(i * 2 + k)];
    s.opacity_logits(i) = logits[static_cast<std::size_t>(i)];
    for (std::int64_t k = 0; k < channels; ++k)
      s.features(i, k) = features[static_cast<std::size_t>(i * channels + k)];
  }
  if (!(s.means_in_tile.allFinite() && s.quats.allFinite() && s.log_scales.allFinite() &&
        s.opacity_logits.allFinite() && s.features.allFinite())) {
    FailFile(file.name(), "the surfel arrays hold non-finite values");
  }

  model.image_names = file.ReadStrings(kImageNames);
  std::int64_t m = static_cast<std::int64_t>(model.image_names.size());
  const std::vector<double> gain = ReadShaped<double>(file, kGain, {3, 3}, &m, kImageNames);
  const std::vector<double> bias = ReadShaped<double>(file, kBias, {3}, &m, kImageNames);
  const std::vector<double> ambient = ReadShaped<double>(file, kAmbient, {3}, &m, kImageNames);
  const std::vector<double> offsets = ReadShaped<double>(file, kCameraOffsets, {2}, &m, kImageNames);
  model.radiometry.resize(static_cast<std::size_t>(m));
  model.camera_offsets_px.resize(static_cast<std::size_t>(m));
  for (std::size_t i = 0; i < static_cast<std::size_t>(m); ++i) {
    splat::Radiometry& r = model.radiometry[i];
    for (int a = 0; a < 3; ++a)
      for (int b = 0; b < 3; ++b) r.gain(a, b) = gain[i * 9 + static_cast<std::size_t>(a * 3 + b)];
    for (int a = 0; a < 3; ++a) r.bias(a) = bias[i * 3 + static_cast<std::size_t>(a)];
    for (int a = 0; a < 3; ++a) r.ambient(a) = ambient[i * 3 + static_cast<std::size_t>(a)];
    model.camera_offsets_px[i] = Eigen::Vector2d(offsets[i * 2], offsets[i * 2 + 1]);
  }
  model.attributes = ReadStringMap(file, kAttributesGroup);
  return model;
}

// ---------------------------------------------------------------------------------------------------------------
// PLY
// ---------------------------------------------------------------------------------------------------------------

namespace {

// The 3DGS vertex layout, in file order (docs/formats.md).
constexpr const char* kPlyProperties[] = {"x",       "y",      "z",      "nx",      "ny",      "nz",
                                          "f_dc_0",  "f_dc_1", "f_dc_2", "opacity", "scale_0", "scale_1",
                                          "scale_2", "rot_0",  "rot_1",  "rot_2",   "rot_3"};
constexpr int kPlyStandardCount = 17;
constexpr const char* kPlyExtraFeaturePrefix = "satsplat_feature_";
// Albedo channels that the 3DGS layout carries as f_dc_0..2.
constexpr int kPlyColourChannels = 3;
constexpr double kAlbedoOffset = 0.5;  // 3DGS colour = 0.5 + kShC0 * f_dc

int PlyTypeSize(const std::string& type) {
  if (type == "char" || type == "uchar" || type == "int8" || type == "uint8") return 1;
  if (type == "short" || type == "ushort" || type == "int16" || type == "uint16") return 2;
  if (type == "int" || type == "uint" || type == "int32" || type == "uint32" || type == "float" ||
      type == "float32")
    return 4;
  if (type == "double" || type == "float64") return 8;
  return 0;
}

}  // namespace

namespace {

std::string PlyHeader(std::int64_t count, int channels, int utm_epsg, const Eigen::Vector3d& origin) {
  std::ostringstream header;
  header << "ply\nformat binary_little_endian 1.0\n"
         << "comment satsplat model format_version " << kModelFormatVersion << "\n"
         << "comment frame: tile frame of EPSG:" << utm_epsg << " (x east, y north, z up, metres)"
         << fmt::format(" origin_utm_h {:.6f} {:.6f} {:.6f}", origin.x(), origin.y(), origin.z()) << "\n"
         << "element vertex " << count << "\n";
  for (const char* p : kPlyProperties) header << "property float " << p << "\n";
  for (int c = kPlyColourChannels; c < channels; ++c)
    header << "property float " << kPlyExtraFeaturePrefix << c << "\n";
  header << "end_header\n";
  return header.str();
}

// Appends the vertices of `s` to `bytes` in the layout of PlyHeader.
void AppendPlyRows(const splat::Surfels<float>& s, std::string* bytes) {
  const int per_vertex = kPlyStandardCount + s.channels() - kPlyColourChannels;
  std::vector<float> row(static_cast<std::size_t>(per_vertex));
  bytes->reserve(bytes->size() + static_cast<std::size_t>(s.size()) * row.size() * sizeof(float));
  for (int i = 0; i < s.size(); ++i) {
    Eigen::Quaterniond q(s.quats(i, 0), s.quats(i, 1), s.quats(i, 2), s.quats(i, 3));
    const double qn = q.norm();
    const Eigen::Vector3d normal =
        qn > 0 ? Eigen::Vector3d(q.normalized().toRotationMatrix().col(2)) : Eigen::Vector3d::UnitZ();
    std::size_t k = 0;
    for (int a = 0; a < 3; ++a) row[k++] = s.means_in_tile(i, a);
    for (int a = 0; a < 3; ++a) row[k++] = static_cast<float>(normal(a));
    for (int a = 0; a < kPlyColourChannels; ++a)
      row[k++] = static_cast<float>((s.features(i, a) - kAlbedoOffset) / kShC0);
    row[k++] = s.opacity_logits(i);
    row[k++] = s.log_scales(i, 0);
    row[k++] = s.log_scales(i, 1);
    row[k++] = static_cast<float>(std::min(s.log_scales(i, 0), s.log_scales(i, 1)) + std::log(kPlyThinAxisRatio));
    for (int a = 0; a < 4; ++a) row[k++] = s.quats(i, a);
    for (int c = kPlyColourChannels; c < s.channels(); ++c) row[k++] = s.features(i, c);
    bytes->append(reinterpret_cast<const char*>(row.data()), row.size() * sizeof(float));
  }
}

void CheckPlySurfels(const std::string& name, const splat::Surfels<float>& s) {
  try {
    s.Check();
  } catch (const std::invalid_argument& e) {
    FailFile(name, "cannot write the PLY: {}", e.what());
  }
  if (s.channels() < kPlyColourChannels) {
    FailFile(name, "cannot write the PLY: {} feature channels, the 3DGS layout needs albedo RGB (3)",
             s.channels());
  }
}

}  // namespace

void WriteModelPly(const fs::path& path, const StoredModel& model) {
  const splat::Surfels<float>& s = model.surfels;
  CheckPlySurfels(path.string(), s);
  std::string bytes = PlyHeader(s.size(), s.channels(), model.utm_epsg, model.origin_utm_h);
  AppendPlyRows(s, &bytes);
  WriteTextAtomically(path, bytes);
}

// ---------------------------------------------------------------------------------------------------------------
// Streamed models
// ---------------------------------------------------------------------------------------------------------------

ModelStreamWriter::ModelStreamWriter(const fs::path& h5, const fs::path& ply, int utm_epsg,
                                     const Eigen::Vector3d& origin_utm_h, std::int64_t total, int channels,
                                     const std::map<std::string, std::string>& attributes)
    : h5_(h5), ply_(ply), h5_tmp_(TemporaryPathFor(h5)), total_(total), channels_(channels) {
  SATSPLAT_CHECK(total >= 0 && channels >= kPlyColourChannels, "{}: bad stream of {} surfels with {} channels",
                 h5.string(), total, channels);
  file_ = std::make_unique<Hdf5File>(Hdf5File::Create(h5_tmp_, h5.string()));
  file_->WriteAttribute("/", "format", kModelFormatName);
  file_->WriteAttribute("/", "format_version", std::int64_t{kModelFormatVersion});
  file_->WriteAttribute("/", "utm_epsg", std::int64_t{utm_epsg});
  file_->WriteDataset<double>(kOrigin, {3}, {origin_utm_h.x(), origin_utm_h.y(), origin_utm_h.z()});
  file_->CreateDataset<float>(kMeans, {total, 3});
  file_->CreateDataset<float>(kQuats, {total, 4});
  file_->CreateDataset<float>(kLogScales, {total, 2});
  file_->CreateDataset<float>(kOpacityLogits, {total});
  file_->CreateDataset<float>(kFeatures, {total, channels});
  // A merged model has no training images of its own (each tile's radiometry stays in the tile's model).
  file_->WriteStrings(kImageNames, {});
  file_->WriteDataset<double>(kGain, {0, 3, 3}, {});
  file_->WriteDataset<double>(kBias, {0, 3}, {});
  file_->WriteDataset<double>(kAmbient, {0, 3}, {});
  file_->WriteDataset<double>(kCameraOffsets, {0, 2}, {});
  WriteStringMap(*file_, kAttributesGroup, attributes);
  if (!ply_.empty()) {
    ply_tmp_ = TemporaryPathFor(ply_);
    ply_out_.open(ply_tmp_, std::ios::binary | std::ios::trunc);
    if (!ply_out_) FailFile(ply_.string(), "cannot create the PLY");
    ply_out_ << PlyHeader(total, channels, utm_epsg, origin_utm_h);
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
  CheckPlySurfels(h5_.string(), s);
  file_->WriteRows(kMeans, written_, RowMajorValues(s.means_in_tile));
  file_->WriteRows(kQuats, written_, RowMajorValues(s.quats));
  file_->WriteRows(kLogScales, written_, RowMajorValues(s.log_scales));
  file_->WriteRows(kOpacityLogits, written_, RowMajorValues(s.opacity_logits));
  file_->WriteRows(kFeatures, written_, RowMajorValues(s.features));
  if (ply_out_.is_open()) {
    std::string bytes;
    AppendPlyRows(s, &bytes);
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

splat::Surfels<float> ReadModelPly(const fs::path& path) {
  const std::string name = path.string();
  const std::string bytes = ReadTextFile(path);
  constexpr std::string_view kEnd = "end_header\n";
  const std::size_t end = bytes.find(kEnd);
  if (bytes.rfind("ply\n", 0) != 0 || end == std::string::npos) FailFile(name, "not a PLY file");
  std::istringstream header(bytes.substr(0, end));
  std::string line;
  std::getline(header, line);  // "ply"
  std::int64_t count = -1;
  bool in_vertex = false;
  bool binary_le = false;
  std::map<std::string, int> offset_of;  // property name -> byte offset in a vertex record
  std::map<std::string, std::string> type_of;
  int stride = 0;
  while (std::getline(header, line)) {
    std::istringstream words(line);
    std::string keyword;
    words >> keyword;
    if (keyword == "format") {
      std::string format, version;
      words >> format >> version;
      binary_le = format == "binary_little_endian";
    } else if (keyword == "element") {
      std::string element;
      std::int64_t n = 0;
      words >> element >> n;
      if (element == "vertex") {
        if (count >= 0) FailFile(name, "PLY header has two vertex elements");
        count = n;
        in_vertex = true;
      } else if (count < 0) {
        FailFile(name, "PLY element '{}' comes before the vertices (not supported)", element);
      } else {
        in_vertex = false;  // later elements are ignored
      }
    } else if (keyword == "property" && in_vertex) {
      std::string type, prop;
      words >> type >> prop;
      if (type == "list") FailFile(name, "PLY vertex property lists are not supported");
      const int size = PlyTypeSize(type);
      if (size == 0) FailFile(name, "PLY property '{}' has an unknown type '{}'", prop, type);
      offset_of[prop] = stride;
      type_of[prop] = type;
      stride += size;
    }
  }
  if (!binary_le) FailFile(name, "PLY format is not binary_little_endian");
  if (count < 0) FailFile(name, "PLY header has no vertex element");
  for (int k = 0; k < kPlyStandardCount; ++k) {
    const std::string p = kPlyProperties[k];
    if (p == "nx" || p == "ny" || p == "nz" || p == "scale_2") continue;  // derived; not read back
    if (!offset_of.count(p)) FailFile(name, "PLY has no vertex property '{}'", p);
    if (type_of[p] != "float" && type_of[p] != "float32") FailFile(name, "PLY property '{}' is not float", p);
  }
  int extra = 0;
  while (offset_of.count(kPlyExtraFeaturePrefix + std::to_string(kPlyColourChannels + extra))) ++extra;
  const std::size_t data_begin = end + kEnd.size();
  const std::size_t needed = static_cast<std::size_t>(count) * static_cast<std::size_t>(stride);
  if (bytes.size() - data_begin < needed) {
    FailFile(name, "PLY is short: {} vertices of {} bytes need {} bytes, the file has {}", count, stride, needed,
             bytes.size() - data_begin);
  }
  splat::Surfels<float> s(static_cast<int>(count), kPlyColourChannels + extra);
  const auto get = [&](std::int64_t i, const std::string& prop) {
    float v;
    std::memcpy(&v, bytes.data() + data_begin + static_cast<std::size_t>(i) * stride + offset_of.at(prop),
                sizeof v);
    return v;
  };
  for (std::int64_t i = 0; i < count; ++i) {
    s.means_in_tile.row(i) << get(i, "x"), get(i, "y"), get(i, "z");
    s.quats.row(i) << get(i, "rot_0"), get(i, "rot_1"), get(i, "rot_2"), get(i, "rot_3");
    s.log_scales.row(i) << get(i, "scale_0"), get(i, "scale_1");
    s.opacity_logits(i) = get(i, "opacity");
    for (int c = 0; c < kPlyColourChannels; ++c) {
      s.features(i, c) = static_cast<float>(kAlbedoOffset + kShC0 * get(i, "f_dc_" + std::to_string(c)));
    }
    for (int c = kPlyColourChannels; c < kPlyColourChannels + extra; ++c) {
      s.features(i, c) = get(i, kPlyExtraFeaturePrefix + std::to_string(c));
    }
  }
  return s;
}

// ---------------------------------------------------------------------------------------------------------------
// Checkpoint arrays
// ---------------------------------------------------------------------------------------------------------------

void WriteArraysHdf5(const fs::path& path, const std::map<std::string, NamedArray>& arrays,
                     const std::map<std::string, std::string>& attributes) {
  const std::string name = path.string();
  for (const auto& [key, array] : arrays) {
    if (key.empty() || key.front() == '/' || key.back() == '/' || key.find("//") != std::string::npos) {
      FailFile(name, "array name '{}' is not a valid path (non-empty, no leading, trailing or double '/')", key);
    }
    std::int64_t n = 1;
    for (const std::int64_t d : array.dims) n *= d;
    if (n != static_cast<std::int64_t>(array.values.size())) {
      FailFile(name, "array '{}' has {} values for dimensions {}", key, array.values.size(),
               ShapeText(array.dims));
    }
  }
  WriteAtomically(path, [&](const fs::path& tmp) {
    Hdf5File file = Hdf5File::Create(tmp, name);
    file.WriteAttribute("/", "format", kArraysFormatName);
    file.WriteAttribute("/", "format_version", std::int64_t{kArraysFormatVersion});
    file.CreateGroup(kArraysGroup);
    for (const auto& [key, array] : arrays) {
      file.WriteDataset<double>(std::string(kArraysGroup) + "/" + key, array.dims, array.values);
    }
    WriteStringMap(file, kAttributesGroup, attributes);
    file.Close();
  });
}

void ReadArraysHdf5(const fs::path& path, std::map<std::string, NamedArray>* arrays,
                    std::map<std::string, std::string>* attributes) {
  const Hdf5File file = Hdf5File::OpenReadOnly(path);
  CheckFormat(file, kArraysFormatName, kArraysFormatVersion);
  if (arrays != nullptr) {
    arrays->clear();
    for (const std::string& key : file.ListDatasets(kArraysGroup)) {
      Hdf5Array<double> a = file.ReadDataset<double>(std::string(kArraysGroup) + "/" + key);
      (*arrays)[key] = NamedArray{std::move(a.dims), std::move(a.values)};
    }
  }
  if (attributes != nullptr) *attributes = ReadStringMap(file, kAttributesGroup);
}

}  // namespace satsplat::io
