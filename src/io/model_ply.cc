// The surfels as a PLY in the 3DGS layout (docs/formats.md, "The surfels as PLY (model.ply), for
// Gaussian-splatting viewers"): WriteModelPly, ReadModelPly, and the header and vertex layout the streamed writer
// shares.

#include <Eigen/Geometry>
#include <bit>
#include <cmath>
#include <cstring>
#include <sstream>

#include "io/model_schema.h"
#include "io/model_store.h"
#include "util/atomic_file.h"
#include "util/error.h"

namespace satsplat::io {
namespace fs = std::filesystem;
using schema::kPlyColourChannels;

static_assert(std::endian::native == std::endian::little,
              "the PLY writer copies little-endian floats as they are");

namespace {

// The 3DGS vertex layout, in file order (docs/formats.md).
constexpr const char* kPlyProperties[] = {"x",       "y",      "z",      "nx",      "ny",      "nz",
                                          "f_dc_0",  "f_dc_1", "f_dc_2", "opacity", "scale_0", "scale_1",
                                          "scale_2", "rot_0",  "rot_1",  "rot_2",   "rot_3"};
constexpr int kPlyStandardCount = 17;
constexpr const char* kPlyExtraFeaturePrefix = "satsplat_feature_";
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

namespace schema {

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

}  // namespace schema

void WriteModelPly(const fs::path& path, const StoredModel& model) {
  const splat::Surfels<float>& s = model.surfels;
  schema::CheckPlySurfels(path.string(), s);
  std::string bytes = schema::PlyHeader(s.size(), s.channels(), model.utm_epsg, model.origin_utm_h);
  schema::AppendPlyRows(s, &bytes);
  WriteTextAtomically(path, bytes);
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

}  // namespace satsplat::io
