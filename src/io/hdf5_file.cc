#include "io/hdf5_file.h"

#include <fmt/ranges.h>
#include <hdf5.h>

#include <algorithm>
#include <cstdint>
#include <functional>
#include <type_traits>
#include <utility>

#include "util/error.h"
#include "util/memory.h"

namespace satsplat::io {
namespace fs = std::filesystem;

static_assert(std::is_same_v<hid_t, std::int64_t>, "hdf5_file.h stores hid_t as std::int64_t (HDF5 >= 1.10)");

namespace {

// Switches off HDF5's automatic printing of its error stack (it would write to stderr on every probe, such as
// H5Fis_hdf5 on a text file); our exceptions carry the innermost HDF5 message instead. Called before each
// public operation that may fail, since HDF5 keeps the setting per thread in thread-safe builds.
void SilenceHdf5() { H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr); }

// The description of the innermost (first) record of HDF5's current error stack, or "".
std::string Hdf5Message() {
  std::string out;
  H5Ewalk2(
      H5E_DEFAULT, H5E_WALK_DOWNWARD,
      [](unsigned n, const H5E_error2_t* err, void* data) -> herr_t {
        auto* text = static_cast<std::string*>(data);
        if (n == 0 && err->desc != nullptr) *text = err->desc;
        return 0;
      },
      &out);
  H5Eclear2(H5E_DEFAULT);
  return out;
}

// Owner of one HDF5 identifier, closed with the matching H5?close.
class Handle {
 public:
  using Closer = herr_t (*)(hid_t);
  Handle() = default;
  Handle(hid_t id, Closer closer) : id_(id), closer_(closer) {}
  ~Handle() { Reset(); }
  Handle(Handle&& o) noexcept : id_(std::exchange(o.id_, -1)), closer_(o.closer_) {}
  Handle& operator=(Handle&& o) noexcept {
    if (this != &o) {
      Reset();
      id_ = std::exchange(o.id_, -1);
      closer_ = o.closer_;
    }
    return *this;
  }
  Handle(const Handle&) = delete;
  Handle& operator=(const Handle&) = delete;
  hid_t get() const { return id_; }
  bool valid() const { return id_ >= 0; }

 private:
  void Reset() {
    if (id_ >= 0 && closer_ != nullptr) closer_(id_);
    id_ = -1;
  }
  hid_t id_ = -1;
  Closer closer_ = nullptr;
};

std::string Normalise(const std::string& object_path) {
  std::string p = object_path;
  while (!p.empty() && p.front() == '/') p.erase(p.begin());
  while (!p.empty() && p.back() == '/') p.pop_back();
  return p;
}

std::string Quoted(const std::string& object_path) {
  const std::string p = Normalise(object_path);
  return "'" + (p.empty() ? std::string("/") : p) + "'";
}

template <typename T>
hid_t NativeType() {
  if constexpr (std::is_same_v<T, float>) {
    return H5T_NATIVE_FLOAT;
  } else if constexpr (std::is_same_v<T, double>) {
    return H5T_NATIVE_DOUBLE;
  } else if constexpr (std::is_same_v<T, std::int64_t>) {
    return H5T_NATIVE_INT64;
  } else {
    static_assert(std::is_same_v<T, std::uint8_t>, "Hdf5File: float, double, int64 or uint8 only");
    return H5T_NATIVE_UINT8;
  }
}

// The file type of T: little-endian IEEE floats and integers, whatever the writing machine.
template <typename T>
hid_t FileType() {
  if constexpr (std::is_same_v<T, float>) {
    return H5T_IEEE_F32LE;
  } else if constexpr (std::is_same_v<T, double>) {
    return H5T_IEEE_F64LE;
  } else if constexpr (std::is_same_v<T, std::int64_t>) {
    return H5T_STD_I64LE;
  } else {
    return H5T_STD_U8LE;
  }
}

Handle VariableStringType() {
  Handle t(H5Tcopy(H5T_C_S1), H5Tclose);
  H5Tset_size(t.get(), H5T_VARIABLE);
  H5Tset_cset(t.get(), H5T_CSET_UTF8);
  return t;
}

// satsplat writes strings fixed-length (NUL-terminated, UTF-8), one record of `bytes` bytes per value: reading
// them back never goes through the file's global heap, where variable-length strings live and where libhdf5
// 1.10 (Debian 12) crashes or loops forever on some corrupt heaps (docs/reliability.md, "Fuzzing"). Variable-
// length strings, as other writers and earlier satsplat files have, are still read.
Handle FixedStringType(std::size_t bytes) {
  Handle t(H5Tcopy(H5T_C_S1), H5Tclose);
  H5Tset_size(t.get(), std::max<std::size_t>(1, bytes));
  H5Tset_strpad(t.get(), H5T_STR_NULLTERM);
  H5Tset_cset(t.get(), H5T_CSET_UTF8);
  return t;
}

// A fixed-length string attribute lives in its object's header (at most 64 KiB); a larger record size is corrupt.
constexpr std::size_t kMaxFixedStringRecordBytes = std::size_t(1) << 16;

// An attribute lives in its object's header, which holds at most 64 KiB: longer string values (a long
// configuration) are written variable-length, in the global heap.
constexpr std::size_t kMaxFixedStringAttributeBytes = 60000;

std::int64_t Product(const std::vector<std::int64_t>& dims) {
  std::int64_t n = 1;
  for (const std::int64_t d : dims) n *= d;
  return n;
}

// Refuses to read a dataset whose shape asks for more memory than the allocation budget (util/memory.h: a city
// tile's model of 10 million surfels of 16 floats is 640 MB; a corrupt header can claim 2^60 elements), or,
// stored without filters, more bytes than the file holds for it: a corrupt header, not data (an unfiltered
// dataset's storage is exactly its elements, `file_element_bytes` each; 0: variable-length elements, whose
// storage is not known here). Reports through `fail`, naming the dataset.
template <typename FailFn>
void CheckReadSize(hid_t dset, const std::string& path, const std::vector<std::int64_t>& dims,
                   std::size_t file_element_bytes, std::size_t memory_element_bytes, FailFn&& fail) {
  double elements = 1;  // a double: a product of header dimensions cannot overflow it
  for (const std::int64_t d : dims) elements *= double(std::max<std::int64_t>(d, 0));
  const double bytes = elements * double(std::max<std::size_t>(1, memory_element_bytes));
  const auto shape = [&] { return fmt::format("{}", fmt::join(dims, " x ")); };
  if (bytes > double(AllocationBudgetBytes())) {
    fail(
        fmt::format("dataset {} claims a shape of {} ({:.0f} MiB), more than the allocation budget of {} MiB "
                    "(job.max_alloc_mib)",
                    Quoted(path), shape(), bytes / double(1 << 20), AllocationBudgetBytes() >> 20));
  }
  const auto count = static_cast<std::uint64_t>(elements);
  if (file_element_bytes == 0 || count == 0) return;
  Handle dcpl(H5Dget_create_plist(dset), H5Pclose);
  if (dcpl.valid() && H5Pget_nfilters(dcpl.get()) > 0) return;  // compressed: the storage can be smaller
  const std::uint64_t stored = H5Dget_storage_size(dset);
  if (stored < count * file_element_bytes) {
    fail(
        fmt::format("dataset {} of shape {} needs {} bytes but the file holds {} for it: the file is truncated "
                    "or corrupt",
                    Quoted(path), shape(), count * file_element_bytes, stored));
  }
}

}  // namespace

Hdf5File Hdf5File::Create(const fs::path& path, const std::string& display_name) {
  SilenceHdf5();
  const std::string name = display_name.empty() ? path.string() : display_name;
  const hid_t id = H5Fcreate(path.c_str(), H5F_ACC_TRUNC, H5P_DEFAULT, H5P_DEFAULT);
  if (id < 0) FailFile(name, "cannot create HDF5 file: {}", Hdf5Message());
  return Hdf5File(id, name);
}

Hdf5File Hdf5File::OpenReadOnly(const fs::path& path) {
  SilenceHdf5();
  const std::string name = path.string();
  std::error_code ec;
  if (!fs::exists(path, ec)) FailFile(name, "no such file");
  if (!fs::is_regular_file(path, ec)) FailFile(name, "not a regular file");
  if (H5Fis_hdf5(path.c_str()) <= 0) {
    H5Eclear2(H5E_DEFAULT);
    FailFile(name, "not an HDF5 file");
  }
  const hid_t id = H5Fopen(path.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT);
  if (id < 0) FailFile(name, "cannot open HDF5 file: {}", Hdf5Message());
  return Hdf5File(id, name);
}

Hdf5File::~Hdf5File() {
  if (id_ >= 0) H5Fclose(id_);
}

Hdf5File::Hdf5File(Hdf5File&& other) noexcept : id_(std::exchange(other.id_, -1)), name_(std::move(other.name_)) {}

Hdf5File& Hdf5File::operator=(Hdf5File&& other) noexcept {
  if (this != &other) {
    if (id_ >= 0) H5Fclose(id_);
    id_ = std::exchange(other.id_, -1);
    name_ = std::move(other.name_);
  }
  return *this;
}

void Hdf5File::Fail(const std::string& problem) const {
  const std::string detail = Hdf5Message();
  throw FileError(name_, detail.empty() ? problem : problem + " (HDF5: " + detail + ")");
}

void Hdf5File::Close() {
  if (id_ < 0) return;
  SilenceHdf5();
  if (H5Fflush(id_, H5F_SCOPE_LOCAL) < 0) {
    H5Fclose(std::exchange(id_, -1));
    Fail("cannot flush HDF5 file");
  }
  if (H5Fclose(std::exchange(id_, -1)) < 0) Fail("cannot close HDF5 file");
}

bool Hdf5File::Exists(const std::string& object_path) const {
  SilenceHdf5();
  const std::string p = Normalise(object_path);
  if (p.empty()) return true;
  // H5Lexists fails (rather than answering false) when an intermediate group is missing: walk the path.
  std::size_t pos = 0;
  while (true) {
    const std::size_t slash = p.find('/', pos);
    const std::string prefix = p.substr(0, slash);
    if (H5Lexists(id_, prefix.c_str(), H5P_DEFAULT) <= 0) {
      H5Eclear2(H5E_DEFAULT);
      return false;
    }
    if (slash == std::string::npos) break;
    pos = slash + 1;
  }
  Handle obj(H5Oopen(id_, p.c_str(), H5P_DEFAULT), H5Oclose);
  if (!obj.valid()) {
    H5Eclear2(H5E_DEFAULT);
    return false;  // a dangling soft link
  }
  return true;
}

bool Hdf5File::IsDataset(const std::string& object_path) const {
  if (!Exists(object_path)) return false;
  Handle obj(H5Oopen(id_, Normalise(object_path).c_str(), H5P_DEFAULT), H5Oclose);
  return obj.valid() && H5Iget_type(obj.get()) == H5I_DATASET;
}

std::vector<std::string> Hdf5File::ListDatasets(const std::string& group_path) const {
  SilenceHdf5();
  const std::string p = Normalise(group_path);
  if (!Exists(p)) Fail("no group " + Quoted(p));
  Handle group(H5Gopen2(id_, p.empty() ? "/" : p.c_str(), H5P_DEFAULT), H5Gclose);
  if (!group.valid()) Fail(Quoted(p) + " is not a group");
  std::vector<std::string> names;
  const herr_t status = H5Lvisit(
      group.get(), H5_INDEX_NAME, H5_ITER_INC,
      [](hid_t g, const char* name, const H5L_info_t* info, void* data) -> herr_t {
        if (info->type != H5L_TYPE_HARD) return 0;
        const hid_t obj = H5Oopen(g, name, H5P_DEFAULT);
        if (obj < 0) return -1;
        if (H5Iget_type(obj) == H5I_DATASET) static_cast<std::vector<std::string>*>(data)->emplace_back(name);
        H5Oclose(obj);
        return 0;
      },
      &names);
  if (status < 0) Fail("cannot list the datasets of " + Quoted(p));
  std::sort(names.begin(), names.end());
  return names;
}

void Hdf5File::CreateGroup(const std::string& group_path) {
  SilenceHdf5();
  const std::string p = Normalise(group_path);
  if (p.empty() || Exists(p)) return;
  Handle lcpl(H5Pcreate(H5P_LINK_CREATE), H5Pclose);
  H5Pset_create_intermediate_group(lcpl.get(), 1);
  Handle group(H5Gcreate2(id_, p.c_str(), lcpl.get(), H5P_DEFAULT, H5P_DEFAULT), H5Gclose);
  if (!group.valid()) Fail("cannot create group " + Quoted(p));
}

template <typename T>
void Hdf5File::WriteDataset(const std::string& dataset_path, const std::vector<std::int64_t>& dims,
                            const std::vector<T>& values) {
  SilenceHdf5();
  const std::string p = Normalise(dataset_path);
  if (p.empty()) Fail("a dataset needs a name");
  for (const std::int64_t d : dims) {
    if (d < 0) Fail("negative dimension for dataset " + Quoted(p));
  }
  if (Product(dims) != static_cast<std::int64_t>(values.size())) {
    Fail(fmt::format("dataset {}: {} values for dimensions of {} elements", Quoted(p), values.size(),
                     Product(dims)));
  }
  if (Exists(p)) Fail("dataset " + Quoted(p) + " exists already");
  const std::vector<hsize_t> hdims(dims.begin(), dims.end());
  Handle space(dims.empty() ? H5Screate(H5S_SCALAR)
                            : H5Screate_simple(static_cast<int>(hdims.size()), hdims.data(), nullptr),
               H5Sclose);
  Handle lcpl(H5Pcreate(H5P_LINK_CREATE), H5Pclose);
  H5Pset_create_intermediate_group(lcpl.get(), 1);
  Handle dset(H5Dcreate2(id_, p.c_str(), FileType<T>(), space.get(), lcpl.get(), H5P_DEFAULT, H5P_DEFAULT),
              H5Dclose);
  if (!dset.valid()) Fail("cannot create dataset " + Quoted(p));
  if (!values.empty() && H5Dwrite(dset.get(), NativeType<T>(), H5S_ALL, H5S_ALL, H5P_DEFAULT, values.data()) < 0) {
    Fail("cannot write dataset " + Quoted(p));
  }
}

template <typename T>
void Hdf5File::CreateDataset(const std::string& dataset_path, const std::vector<std::int64_t>& dims) {
  SilenceHdf5();
  const std::string p = Normalise(dataset_path);
  if (p.empty() || dims.empty()) Fail("a dataset written by rows needs a name and dimensions");
  for (const std::int64_t d : dims) {
    if (d < 0) Fail("negative dimension for dataset " + Quoted(p));
  }
  if (Exists(p)) Fail("dataset " + Quoted(p) + " exists already");
  const std::vector<hsize_t> hdims(dims.begin(), dims.end());
  Handle space(H5Screate_simple(static_cast<int>(hdims.size()), hdims.data(), nullptr), H5Sclose);
  Handle lcpl(H5Pcreate(H5P_LINK_CREATE), H5Pclose);
  H5Pset_create_intermediate_group(lcpl.get(), 1);
  Handle dset(H5Dcreate2(id_, p.c_str(), FileType<T>(), space.get(), lcpl.get(), H5P_DEFAULT, H5P_DEFAULT),
              H5Dclose);
  if (!dset.valid()) Fail("cannot create dataset " + Quoted(p));
}

template <typename T>
void Hdf5File::WriteRows(const std::string& dataset_path, std::int64_t row0, const std::vector<T>& values) {
  const std::string p = Normalise(dataset_path);
  const std::vector<std::int64_t> dims = DatasetDims(p);
  SilenceHdf5();
  const std::int64_t per_row = Product(std::vector<std::int64_t>(dims.begin() + 1, dims.end()));
  if (dims.empty() || per_row == 0 || std::int64_t(values.size()) % per_row != 0) {
    Fail(fmt::format("dataset {}: {} values are not whole rows", Quoted(p), values.size()));
  }
  const std::int64_t rows = std::int64_t(values.size()) / per_row;
  if (rows == 0) return;
  if (row0 < 0 || row0 + rows > dims[0]) {
    Fail(fmt::format("dataset {}: rows {}..{} outside its {} rows", Quoted(p), row0, row0 + rows, dims[0]));
  }
  Handle dset(H5Dopen2(id_, p.c_str(), H5P_DEFAULT), H5Dclose);
  Handle file_space(H5Dget_space(dset.get()), H5Sclose);
  std::vector<hsize_t> start(dims.size(), 0), count(dims.begin(), dims.end());
  start[0] = hsize_t(row0), count[0] = hsize_t(rows);
  H5Sselect_hyperslab(file_space.get(), H5S_SELECT_SET, start.data(), nullptr, count.data(), nullptr);
  Handle mem_space(H5Screate_simple(static_cast<int>(count.size()), count.data(), nullptr), H5Sclose);
  if (H5Dwrite(dset.get(), NativeType<T>(), mem_space.get(), file_space.get(), H5P_DEFAULT, values.data()) < 0) {
    Fail("cannot write rows of dataset " + Quoted(p));
  }
}

std::vector<std::int64_t> Hdf5File::DatasetDims(const std::string& dataset_path) const {
  SilenceHdf5();
  const std::string p = Normalise(dataset_path);
  if (!IsDataset(p)) Fail("no dataset " + Quoted(p));
  Handle dset(H5Dopen2(id_, p.c_str(), H5P_DEFAULT), H5Dclose);
  Handle space(H5Dget_space(dset.get()), H5Sclose);
  const int rank = H5Sget_simple_extent_ndims(space.get());
  if (rank < 0) Fail("cannot read the shape of dataset " + Quoted(p));
  std::vector<hsize_t> hdims(static_cast<std::size_t>(rank));
  H5Sget_simple_extent_dims(space.get(), hdims.data(), nullptr);
  return std::vector<std::int64_t>(hdims.begin(), hdims.end());
}

Hdf5Type Hdf5File::DatasetType(const std::string& dataset_path) const {
  SilenceHdf5();
  const std::string p = Normalise(dataset_path);
  if (!IsDataset(p)) Fail("no dataset " + Quoted(p));
  Handle dset(H5Dopen2(id_, p.c_str(), H5P_DEFAULT), H5Dclose);
  Handle type(H5Dget_type(dset.get()), H5Tclose);
  const H5T_class_t cls = H5Tget_class(type.get());
  const std::size_t size = H5Tget_size(type.get());
  if (cls == H5T_FLOAT) return size == 4 ? Hdf5Type::kFloat32 : Hdf5Type::kFloat64;
  if (cls == H5T_INTEGER)
    return size == 1 && H5Tget_sign(type.get()) == H5T_SGN_NONE ? Hdf5Type::kUInt8 : Hdf5Type::kInt64;
  Fail("dataset " + Quoted(p) + " is not numeric");
}

template <typename T>
Hdf5Array<T> Hdf5File::ReadDataset(const std::string& dataset_path) const {
  const std::string p = Normalise(dataset_path);
  Hdf5Array<T> out;
  out.dims = DatasetDims(p);
  Handle dset(H5Dopen2(id_, p.c_str(), H5P_DEFAULT), H5Dclose);
  Handle type(H5Dget_type(dset.get()), H5Tclose);
  const H5T_class_t cls = H5Tget_class(type.get());
  if (cls != H5T_FLOAT && cls != H5T_INTEGER) Fail("dataset " + Quoted(p) + " is not numeric");
  CheckReadSize(dset.get(), p, out.dims, H5Tget_size(type.get()), sizeof(T),
                [this](const std::string& m) { Fail(m); });
  out.values.resize(static_cast<std::size_t>(Product(out.dims)));
  if (!out.values.empty() &&
      H5Dread(dset.get(), NativeType<T>(), H5S_ALL, H5S_ALL, H5P_DEFAULT, out.values.data()) < 0) {
    Fail("cannot read dataset " + Quoted(p));
  }
  return out;
}

void Hdf5File::WriteStrings(const std::string& dataset_path, const std::vector<std::string>& values) {
  SilenceHdf5();
  const std::string p = Normalise(dataset_path);
  if (p.empty()) Fail("a dataset needs a name");
  if (Exists(p)) Fail("dataset " + Quoted(p) + " exists already");
  const hsize_t n = values.size();
  Handle space(H5Screate_simple(1, &n, nullptr), H5Sclose);
  std::size_t longest = 0;
  for (const std::string& v : values) longest = std::max(longest, v.size());
  const std::size_t record = longest + 1;  // room for the terminating NUL
  Handle type = FixedStringType(record);
  Handle lcpl(H5Pcreate(H5P_LINK_CREATE), H5Pclose);
  H5Pset_create_intermediate_group(lcpl.get(), 1);
  Handle dset(H5Dcreate2(id_, p.c_str(), type.get(), space.get(), lcpl.get(), H5P_DEFAULT, H5P_DEFAULT), H5Dclose);
  if (!dset.valid()) Fail("cannot create dataset " + Quoted(p));
  std::vector<char> buffer(values.size() * record, '\0');
  for (std::size_t i = 0; i < values.size(); ++i)
    std::copy(values[i].begin(), values[i].end(), &buffer[i * record]);
  if (!values.empty() && H5Dwrite(dset.get(), type.get(), H5S_ALL, H5S_ALL, H5P_DEFAULT, buffer.data()) < 0) {
    Fail("cannot write dataset " + Quoted(p));
  }
}

std::vector<std::string> Hdf5File::ReadStrings(const std::string& dataset_path) const {
  const std::string p = Normalise(dataset_path);
  const std::vector<std::int64_t> dims = DatasetDims(p);
  if (dims.size() != 1) Fail(fmt::format("dataset {} has {} dimensions, expected 1", Quoted(p), dims.size()));
  Handle dset(H5Dopen2(id_, p.c_str(), H5P_DEFAULT), H5Dclose);
  Handle type(H5Dget_type(dset.get()), H5Tclose);
  if (H5Tget_class(type.get()) != H5T_STRING) Fail("dataset " + Quoted(p) + " does not hold strings");
  const std::size_t n = static_cast<std::size_t>(dims[0]);
  const bool variable = H5Tis_variable_str(type.get()) > 0;
  const std::size_t record = variable ? sizeof(char*) : H5Tget_size(type.get());
  if (!variable && record > kMaxFixedStringRecordBytes) {
    Fail(fmt::format("dataset {} claims strings of {} bytes each: the file is corrupt", Quoted(p), record));
  }
  CheckReadSize(dset.get(), p, dims, variable ? 0 : record, record, [this](const std::string& m) { Fail(m); });
  std::vector<std::string> out;
  out.reserve(n);
  if (n == 0) return out;
  if (variable) {
    Handle mem = VariableStringType();
    std::vector<char*> pointers(n, nullptr);
    if (H5Dread(dset.get(), mem.get(), H5S_ALL, H5S_ALL, H5P_DEFAULT, pointers.data()) < 0) {
      Fail("cannot read dataset " + Quoted(p));
    }
    for (char* s : pointers) {
      out.emplace_back(s != nullptr ? s : "");
      H5free_memory(s);
    }
  } else {
    // Fixed-length strings (as other writers produce): n records of `size` bytes, NUL- or space-padded.
    const std::size_t size = H5Tget_size(type.get());
    std::vector<char> buffer(n * size);
    if (H5Dread(dset.get(), type.get(), H5S_ALL, H5S_ALL, H5P_DEFAULT, buffer.data()) < 0) {
      Fail("cannot read dataset " + Quoted(p));
    }
    for (std::size_t i = 0; i < n; ++i) {
      std::string s(buffer.data() + i * size, size);
      s.erase(std::find(s.begin(), s.end(), '\0'), s.end());
      out.push_back(std::move(s));
    }
  }
  return out;
}

namespace {

// Opens the object an attribute lives on; `fail` reports a missing object.
template <typename FailFn>
Handle OpenObject(hid_t file, const std::string& object_path, FailFn&& fail) {
  const std::string p = Normalise(object_path);
  Handle obj(H5Oopen(file, p.empty() ? "/" : p.c_str(), H5P_DEFAULT), H5Oclose);
  if (!obj.valid()) fail("no object " + Quoted(p));
  return obj;
}

}  // namespace

void Hdf5File::WriteAttribute(const std::string& object_path, const std::string& name, const std::string& value) {
  SilenceHdf5();
  Handle obj = OpenObject(id_, object_path, [this](const std::string& m) { Fail(m); });
  if (H5Aexists(obj.get(), name.c_str()) > 0) H5Adelete(obj.get(), name.c_str());
  const bool fixed = value.size() + 1 <= kMaxFixedStringAttributeBytes;
  Handle type = fixed ? FixedStringType(value.size() + 1) : VariableStringType();
  Handle space(H5Screate(H5S_SCALAR), H5Sclose);
  Handle attr(H5Acreate2(obj.get(), name.c_str(), type.get(), space.get(), H5P_DEFAULT, H5P_DEFAULT), H5Aclose);
  const char* data = value.c_str();
  const void* buffer = fixed ? static_cast<const void*>(data) : static_cast<const void*>(&data);
  if (!attr.valid() || H5Awrite(attr.get(), type.get(), buffer) < 0) {
    Fail("cannot write attribute '" + name + "' of " + Quoted(object_path));
  }
}

namespace {

template <typename T>
void WriteNumericAttribute(hid_t file, const std::string& object_path, const std::string& name, T value,
                           const std::function<void(const std::string&)>& fail) {
  Handle obj = OpenObject(file, object_path, fail);
  if (H5Aexists(obj.get(), name.c_str()) > 0) H5Adelete(obj.get(), name.c_str());
  Handle space(H5Screate(H5S_SCALAR), H5Sclose);
  Handle attr(H5Acreate2(obj.get(), name.c_str(), FileType<T>(), space.get(), H5P_DEFAULT, H5P_DEFAULT), H5Aclose);
  if (!attr.valid() || H5Awrite(attr.get(), NativeType<T>(), &value) < 0) {
    fail("cannot write attribute '" + name + "' of " + Quoted(object_path));
  }
}

}  // namespace

void Hdf5File::WriteAttribute(const std::string& object_path, const std::string& name, double value) {
  SilenceHdf5();
  WriteNumericAttribute(id_, object_path, name, value, [this](const std::string& m) { Fail(m); });
}

void Hdf5File::WriteAttribute(const std::string& object_path, const std::string& name, std::int64_t value) {
  SilenceHdf5();
  WriteNumericAttribute(id_, object_path, name, value, [this](const std::string& m) { Fail(m); });
}

bool Hdf5File::HasAttribute(const std::string& object_path, const std::string& name) const {
  SilenceHdf5();
  if (!Exists(object_path)) return false;
  Handle obj = OpenObject(id_, object_path, [this](const std::string& m) { Fail(m); });
  const htri_t has = H5Aexists(obj.get(), name.c_str());
  H5Eclear2(H5E_DEFAULT);
  return has > 0;
}

std::vector<std::string> Hdf5File::AttributeNames(const std::string& object_path) const {
  SilenceHdf5();
  Handle obj = OpenObject(id_, object_path, [this](const std::string& m) { Fail(m); });
  std::vector<std::string> names;
  hsize_t index = 0;
  const herr_t status = H5Aiterate2(
      obj.get(), H5_INDEX_NAME, H5_ITER_INC, &index,
      [](hid_t, const char* name, const H5A_info_t*, void* data) -> herr_t {
        static_cast<std::vector<std::string>*>(data)->emplace_back(name);
        return 0;
      },
      &names);
  if (status < 0) Fail("cannot list the attributes of " + Quoted(object_path));
  return names;
}

namespace {

// An open attribute and its type; `fail` reports a missing one.
struct OpenedAttribute {
  Handle attr;
  Handle type;
};

template <typename FailFn>
OpenedAttribute OpenAttribute(hid_t file, const std::string& object_path, const std::string& name, FailFn&& fail) {
  Handle obj = OpenObject(file, object_path, fail);
  if (H5Aexists(obj.get(), name.c_str()) <= 0) fail("no attribute '" + name + "' on " + Quoted(object_path));
  OpenedAttribute out;
  out.attr = Handle(H5Aopen(obj.get(), name.c_str(), H5P_DEFAULT), H5Aclose);
  if (!out.attr.valid()) fail("cannot open attribute '" + name + "' of " + Quoted(object_path));
  out.type = Handle(H5Aget_type(out.attr.get()), H5Tclose);
  Handle space(H5Aget_space(out.attr.get()), H5Sclose);
  if (H5Sget_simple_extent_npoints(space.get()) != 1) {
    fail("attribute '" + name + "' of " + Quoted(object_path) + " is not a single value");
  }
  return out;
}

}  // namespace

std::string Hdf5File::ReadStringAttribute(const std::string& object_path, const std::string& name) const {
  SilenceHdf5();
  const auto fail = [this](const std::string& m) { Fail(m); };
  OpenedAttribute a = OpenAttribute(id_, object_path, name, fail);
  if (H5Tget_class(a.type.get()) != H5T_STRING) {
    Fail("attribute '" + name + "' of " + Quoted(object_path) + " is not a string");
  }
  if (H5Tis_variable_str(a.type.get()) > 0) {
    Handle mem = VariableStringType();
    char* data = nullptr;
    if (H5Aread(a.attr.get(), mem.get(), &data) < 0) Fail("cannot read attribute '" + name + "'");
    std::string out = data != nullptr ? data : "";
    H5free_memory(data);
    return out;
  }
  const std::size_t size = H5Tget_size(a.type.get());
  if (size > kMaxFixedStringRecordBytes) {
    Fail(
        fmt::format("attribute '{}' of {} claims {} bytes: the file is corrupt", name, Quoted(object_path), size));
  }
  std::string out(size, '\0');
  if (H5Aread(a.attr.get(), a.type.get(), out.data()) < 0) Fail("cannot read attribute '" + name + "'");
  out.erase(std::find(out.begin(), out.end(), '\0'), out.end());
  return out;
}

namespace {

template <typename T, typename FailFn>
T ReadNumericAttribute(hid_t file, const std::string& object_path, const std::string& name, FailFn&& fail) {
  OpenedAttribute a = OpenAttribute(file, object_path, name, fail);
  const H5T_class_t cls = H5Tget_class(a.type.get());
  if (cls != H5T_FLOAT && cls != H5T_INTEGER) {
    fail("attribute '" + name + "' of " + Quoted(object_path) + " is not a number");
  }
  T value{};
  if (H5Aread(a.attr.get(), NativeType<T>(), &value) < 0) fail("cannot read attribute '" + name + "'");
  return value;
}

}  // namespace

double Hdf5File::ReadDoubleAttribute(const std::string& object_path, const std::string& name) const {
  SilenceHdf5();
  return ReadNumericAttribute<double>(id_, object_path, name, [this](const std::string& m) { Fail(m); });
}

std::int64_t Hdf5File::ReadInt64Attribute(const std::string& object_path, const std::string& name) const {
  SilenceHdf5();
  return ReadNumericAttribute<std::int64_t>(id_, object_path, name, [this](const std::string& m) { Fail(m); });
}

#define SATSPLAT_HDF5_INSTANTIATE(T)                                                              \
  template void Hdf5File::WriteDataset<T>(const std::string&, const std::vector<std::int64_t>&,   \
                                          const std::vector<T>&);                                 \
  template Hdf5Array<T> Hdf5File::ReadDataset<T>(const std::string&) const;                       \
  template void Hdf5File::CreateDataset<T>(const std::string&, const std::vector<std::int64_t>&); \
  template void Hdf5File::WriteRows<T>(const std::string&, std::int64_t, const std::vector<T>&);
SATSPLAT_HDF5_INSTANTIATE(float)
SATSPLAT_HDF5_INSTANTIATE(double)
SATSPLAT_HDF5_INSTANTIATE(std::int64_t)
SATSPLAT_HDF5_INSTANTIATE(std::uint8_t)
#undef SATSPLAT_HDF5_INSTANTIATE

}  // namespace satsplat::io
