#include "io/model_schema.h"

#include "io/model_arrays.h"
#include "io/model_store.h"
#include "util/error.h"

namespace satsplat::io::schema {

std::string ShapeText(const std::vector<std::int64_t>& dims) {
  std::string s = "[";
  for (std::size_t i = 0; i < dims.size(); ++i) s += (i ? ", " : "") + std::to_string(dims[i]);
  return s + "]";
}

void CheckShape(const std::string& file_name, const std::string& name, const std::vector<std::int64_t>& dims,
                const std::vector<std::int64_t>& trailing, std::int64_t* rows, const std::string& rows_from) {
  std::vector<std::int64_t> expected{*rows < 0 ? (dims.empty() ? 0 : dims[0]) : *rows};
  expected.insert(expected.end(), trailing.begin(), trailing.end());
  if (dims.size() != expected.size()) {
    FailFile(file_name, "dataset '{}' has shape {}, expected {} dimensions", name, ShapeText(dims),
             expected.size());
  }
  if (*rows >= 0 && dims[0] != *rows) {
    FailFile(file_name, "inconsistent lengths: dataset '{}' has {} rows but '{}' has {}", name, dims[0], rows_from,
             *rows);
  }
  for (std::size_t k = 1; k < expected.size(); ++k) {
    if (trailing[k - 1] >= 0 && dims[k] != trailing[k - 1]) {
      FailFile(file_name, "dataset '{}' has shape {}, expected {}", name, ShapeText(dims), ShapeText(expected));
    }
  }
  *rows = dims[0];
}

void CheckFormat(const Hdf5File& file, const std::string& format, int version) {
  if (!file.HasAttribute("/", kFormatAttribute)) {
    FailFile(file.name(), "not a {} file (no 'format' attribute)", format);
  }
  const std::string found = file.ReadStringAttribute("/", kFormatAttribute);
  if (found != format) FailFile(file.name(), "not a {} file (format '{}')", format, found);
  const std::int64_t found_version = file.ReadInt64Attribute("/", kFormatVersionAttribute);
  if (found_version != version) {
    FailFile(file.name(), "{} format version {}, this satsplat reads version {}", format, found_version, version);
  }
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

void WriteModelHead(Hdf5File& file, int utm_epsg, const Eigen::Vector3d& origin_utm_h) {
  file.WriteAttribute("/", kFormatAttribute, kModelFormatName);
  file.WriteAttribute("/", kFormatVersionAttribute, std::int64_t{kModelFormatVersion});
  file.WriteAttribute("/", kUtmEpsgAttribute, std::int64_t{utm_epsg});
  file.WriteDataset<double>(kOriginDataset, {3}, {origin_utm_h.x(), origin_utm_h.y(), origin_utm_h.z()});
}

}  // namespace satsplat::io::schema
