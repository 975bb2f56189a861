// Generic named arrays in HDF5 (docs/formats.md, "Checkpoint arrays (HDF5), format version 1"): WriteArraysHdf5,
// ReadArraysHdf5.

#include "io/hdf5_file.h"
#include "io/model_schema.h"
#include "io/model_store.h"
#include "util/atomic_file.h"
#include "util/error.h"

namespace satsplat::io {
namespace fs = std::filesystem;
namespace {

// The group holding one dataset per array (docs/formats.md, "Checkpoint arrays (HDF5), format version 1").
constexpr const char* kArraysGroup = "arrays";

}  // namespace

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
               schema::ShapeText(array.dims));
    }
  }
  WriteAtomically(path, [&](const fs::path& tmp) {
    Hdf5File file = Hdf5File::Create(tmp, name);
    file.WriteAttribute("/", schema::kFormatAttribute, kArraysFormatName);
    file.WriteAttribute("/", schema::kFormatVersionAttribute, std::int64_t{kArraysFormatVersion});
    file.CreateGroup(kArraysGroup);
    for (const auto& [key, array] : arrays) {
      file.WriteDataset<double>(std::string(kArraysGroup) + "/" + key, array.dims, array.values);
    }
    schema::WriteStringMap(file, schema::kAttributesGroup, attributes);
    file.Close();
  });
}

void ReadArraysHdf5(const fs::path& path, std::map<std::string, NamedArray>* arrays,
                    std::map<std::string, std::string>* attributes) {
  const Hdf5File file = Hdf5File::OpenReadOnly(path);
  schema::CheckFormat(file, kArraysFormatName, kArraysFormatVersion);
  if (arrays != nullptr) {
    arrays->clear();
    for (const std::string& key : file.ListDatasets(kArraysGroup)) {
      Hdf5Array<double> a = file.ReadDataset<double>(std::string(kArraysGroup) + "/" + key);
      (*arrays)[key] = NamedArray{std::move(a.dims), std::move(a.values)};
    }
  }
  if (attributes != nullptr) *attributes = schema::ReadStringMap(file, schema::kAttributesGroup);
}

}  // namespace satsplat::io
