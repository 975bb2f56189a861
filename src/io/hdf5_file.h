#pragma once
// A small RAII layer over the HDF5 C API: one open file, named datasets of float / double / int64 / uint8 with
// their dimensions, datasets of strings, and string / double / int64 attributes on the file, a group or a
// dataset. Objects are named by path ("surfels/means_in_tile"); writing creates the groups on the way.
//
// Every failure throws satsplat::FileError naming the file (its display name: the final name of an atomic write,
// not the temporary one) and the object, e.g. "model.h5: no dataset 'surfels/means_in_tile'". HDF5's own
// printing of its error stack to stderr is switched off; its innermost message is appended to ours instead.

#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

namespace satsplat::io {

// Element types of numeric datasets (stored little-endian, the native layout of every machine we run on).
enum class Hdf5Type { kFloat32, kFloat64, kInt64, kUInt8 };

// The contents of one numeric dataset: row-major values with their dimensions (empty dims = a scalar).
template <typename T>
struct Hdf5Array {
  std::vector<std::int64_t> dims;
  std::vector<T> values;
};

class Hdf5File {
 public:
  // Creates (truncating) `path`. `display_name` names the file in error messages; empty = `path`.
  static Hdf5File Create(const std::filesystem::path& path, const std::string& display_name = "");
  // Opens an existing HDF5 file read-only; FileError "no such file" / "not an HDF5 file".
  static Hdf5File OpenReadOnly(const std::filesystem::path& path);

  ~Hdf5File();
  Hdf5File(Hdf5File&& other) noexcept;
  Hdf5File& operator=(Hdf5File&& other) noexcept;
  Hdf5File(const Hdf5File&) = delete;
  Hdf5File& operator=(const Hdf5File&) = delete;

  const std::string& name() const { return name_; }

  // Flushes and closes the file; errors on close (a full disk) throw here rather than being lost in the
  // destructor. Further calls do nothing.
  void Close();

  // True when an object (group or dataset) exists at `object_path` ("" or "/" is the root group).
  bool Exists(const std::string& object_path) const;
  bool IsDataset(const std::string& object_path) const;
  // Paths (relative to `group_path`, "a/b") of every dataset below the group, recursively, in name order.
  std::vector<std::string> ListDatasets(const std::string& group_path) const;
  void CreateGroup(const std::string& group_path);

  // Numeric datasets. `values.size()` must be the product of `dims`. Writing an existing name is an error.
  template <typename T>
  void WriteDataset(const std::string& dataset_path, const std::vector<std::int64_t>& dims,
                    const std::vector<T>& values);
  template <typename T>
  void WriteDataset(const std::string& dataset_path, const Hdf5Array<T>& array) {
    WriteDataset(dataset_path, array.dims, array.values);
  }
  // A numeric dataset of `dims` written in pieces: CreateDataset<T> makes it (contents undefined until written),
  // WriteRows<T> fills rows [row0, row0 + rows) of its first dimension from row-major `values` (rows times the
  // product of the other dimensions). For datasets too large to hold in memory at once.
  template <typename T>
  void CreateDataset(const std::string& dataset_path, const std::vector<std::int64_t>& dims);
  template <typename T>
  void WriteRows(const std::string& dataset_path, std::int64_t row0, const std::vector<T>& values);
  // Reads a numeric dataset as T (HDF5 converts between numeric types; a string dataset is an error).
  template <typename T>
  Hdf5Array<T> ReadDataset(const std::string& dataset_path) const;
  // Dimensions of a dataset; FileError when there is none.
  std::vector<std::int64_t> DatasetDims(const std::string& dataset_path) const;
  Hdf5Type DatasetType(const std::string& dataset_path) const;

  // One-dimensional datasets of UTF-8 strings (variable length).
  void WriteStrings(const std::string& dataset_path, const std::vector<std::string>& values);
  std::vector<std::string> ReadStrings(const std::string& dataset_path) const;

  // Attributes on the object at `object_path` ("/" for the file). Writing replaces an attribute of that name.
  void WriteAttribute(const std::string& object_path, const std::string& name, const std::string& value);
  void WriteAttribute(const std::string& object_path, const std::string& name, const char* value) {
    WriteAttribute(object_path, name, std::string(value));
  }
  void WriteAttribute(const std::string& object_path, const std::string& name, double value);
  void WriteAttribute(const std::string& object_path, const std::string& name, std::int64_t value);
  bool HasAttribute(const std::string& object_path, const std::string& name) const;
  std::vector<std::string> AttributeNames(const std::string& object_path) const;
  // Readers throw FileError when the attribute is missing or of another kind (string vs number).
  std::string ReadStringAttribute(const std::string& object_path, const std::string& name) const;
  double ReadDoubleAttribute(const std::string& object_path, const std::string& name) const;
  std::int64_t ReadInt64Attribute(const std::string& object_path, const std::string& name) const;

 private:
  Hdf5File(std::int64_t id, std::string name) : id_(id), name_(std::move(name)) {}
  [[noreturn]] void Fail(const std::string& problem) const;

  std::int64_t id_ = -1;  // hid_t
  std::string name_;
};

}  // namespace satsplat::io
