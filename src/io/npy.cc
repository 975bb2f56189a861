#include "io/npy.h"

#include <algorithm>
#include <array>
#include <bit>
#include <cctype>
#include <cstring>
#include <fstream>
#include <optional>
#include <string>

#include "util/atomic_file.h"
#include "util/error.h"

namespace satsplat::io {
namespace {

constexpr std::array<char, 6> kMagic{'\x93', 'N', 'U', 'M', 'P', 'Y'};
// The header's total length (magic, version, length field and dict) is padded to a multiple of this (format
// spec: "padded ... to make the total ... evenly divisible by 64 for alignment purposes").
constexpr std::size_t kHeaderAlignment = 64;

// The value text of `key` in the header dict: from after "'key':" to the matching end of the value.
std::optional<std::string> DictValue(const std::string& header, const std::string& key) {
  for (const char quote : {'\'', '"'}) {
    const std::string k = std::string(1, quote) + key + quote;
    std::size_t p = header.find(k);
    if (p == std::string::npos) continue;
    p = header.find(':', p + k.size());
    if (p == std::string::npos) return std::nullopt;
    ++p;
    while (p < header.size() && std::isspace(static_cast<unsigned char>(header[p]))) ++p;
    if (p >= header.size()) return std::nullopt;
    std::size_t end = p;
    if (header[p] == '(') {
      end = header.find(')', p);
      if (end == std::string::npos) return std::nullopt;
      return header.substr(p, end - p + 1);
    }
    if (header[p] == '\'' || header[p] == '"') {
      end = header.find(header[p], p + 1);
      if (end == std::string::npos) return std::nullopt;
      return header.substr(p + 1, end - p - 1);
    }
    while (end < header.size() && header[end] != ',' && header[end] != '}') ++end;
    std::string v = header.substr(p, end - p);
    while (!v.empty() && std::isspace(static_cast<unsigned char>(v.back()))) v.pop_back();
    return v;
  }
  return std::nullopt;
}

// "(3, 4)" -> {3, 4}; "(5,)" -> {5}; "()" -> {}. nullopt when not a tuple of non-negative integers.
std::optional<std::vector<std::int64_t>> ParseShape(const std::string& text) {
  if (text.size() < 2 || text.front() != '(' || text.back() != ')') return std::nullopt;
  std::vector<std::int64_t> dims;
  std::string item;
  const std::string inner = text.substr(1, text.size() - 2);
  auto flush = [&]() -> bool {
    std::string t;
    for (char c : item)
      if (!std::isspace(static_cast<unsigned char>(c))) t += c;
    item.clear();
    if (t.empty()) return true;
    if (t.back() == 'L') t.pop_back();  // Python 2 longs
    if (t.empty() ||
        !std::all_of(t.begin(), t.end(), [](char c) { return std::isdigit(static_cast<unsigned char>(c)); }))
      return false;
    dims.push_back(std::stoll(t));
    return true;
  };
  for (char c : inner) {
    if (c == ',') {
      if (!flush()) return std::nullopt;
    } else {
      item += c;
    }
  }
  if (!flush()) return std::nullopt;
  return dims;
}

template <typename T>
T ByteSwapped(T v) {
  std::array<unsigned char, sizeof(T)> b;
  std::memcpy(b.data(), &v, sizeof(T));
  std::reverse(b.begin(), b.end());
  std::memcpy(&v, b.data(), sizeof(T));
  return v;
}

}  // namespace

namespace {

// The array of a .npy file; `vector`: a 1-D (D,) array or a (1, D) one, returned as 1 x D.
NpyMatrix ReadNpyArray(const std::filesystem::path& path, bool vector) {
  const std::string p = path.string();
  std::ifstream in(path, std::ios::binary);
  if (!in) FailFile(p, "cannot open the feature file");
  std::array<char, 6> magic{};
  in.read(magic.data(), magic.size());
  if (!in || magic != kMagic) FailFile(p, "not a NumPy .npy file (no \\x93NUMPY magic)");
  unsigned char version[2] = {0, 0};
  in.read(reinterpret_cast<char*>(version), 2);
  if (!in) FailFile(p, "truncated .npy header");
  std::size_t header_len = 0;
  if (version[0] == 1) {
    unsigned char len[2];
    in.read(reinterpret_cast<char*>(len), 2);
    header_len = len[0] | (static_cast<std::size_t>(len[1]) << 8);
  } else if (version[0] == 2 || version[0] == 3) {
    unsigned char len[4];
    in.read(reinterpret_cast<char*>(len), 4);
    header_len = len[0] | (static_cast<std::size_t>(len[1]) << 8) | (static_cast<std::size_t>(len[2]) << 16) |
                 (static_cast<std::size_t>(len[3]) << 24);
  } else {
    FailFile(p, "unsupported .npy version {}.{} (expected 1.0, 2.0 or 3.0)", version[0], version[1]);
  }
  if (!in) FailFile(p, "truncated .npy header");
  std::string header(header_len, '\0');
  in.read(header.data(), static_cast<std::streamsize>(header_len));
  if (!in) FailFile(p, "truncated .npy header");

  const std::optional<std::string> descr = DictValue(header, "descr");
  const std::optional<std::string> fortran = DictValue(header, "fortran_order");
  const std::optional<std::string> shape_text = DictValue(header, "shape");
  if (!descr || !fortran || !shape_text) FailFile(p, "cannot parse the .npy header '{}'", header);
  if (*fortran != "False") FailFile(p, "Fortran-order .npy arrays are not supported (save it C-contiguous)");
  std::optional<std::vector<std::int64_t>> shape = ParseShape(*shape_text);
  if (!shape) FailFile(p, "cannot parse the .npy shape {}", *shape_text);
  if (vector) {
    if (!(shape->size() == 1 || (shape->size() == 2 && (*shape)[0] == 1)) || shape->back() == 0)
      FailFile(p, "expected a feature vector of shape (D,), got shape {}", *shape_text);
    if (shape->size() == 1) shape->insert(shape->begin(), std::int64_t{1});
  } else if (shape->size() != 2) {
    FailFile(p, "expected a 2-D array (N images x D features), got shape {}", *shape_text);
  }

  bool big_endian = false;
  std::size_t item = 0;
  if (descr->size() == 3 && (descr->at(0) == '<' || descr->at(0) == '>' || descr->at(0) == '=') &&
      descr->at(1) == 'f' && (descr->at(2) == '4' || descr->at(2) == '8')) {
    big_endian = descr->at(0) == '>' || (descr->at(0) == '=' && std::endian::native == std::endian::big);
    item = descr->at(2) == '4' ? 4 : 8;
  } else {
    FailFile(p, "unsupported .npy dtype '{}' (expected float32 '<f4' or float64 '<f8')", *descr);
  }
  const bool swap = big_endian != (std::endian::native == std::endian::big);

  NpyMatrix m;
  m.rows = (*shape)[0];
  m.cols = (*shape)[1];
  const std::size_t count = static_cast<std::size_t>(m.rows) * static_cast<std::size_t>(m.cols);
  // The size is checked before anything is allocated, so a corrupt shape cannot ask for terabytes.
  const std::uintmax_t data_bytes = std::filesystem::file_size(path) - static_cast<std::uintmax_t>(in.tellg());
  if (m.cols != 0 &&
      (static_cast<std::uintmax_t>(m.rows) > data_bytes / item / static_cast<std::uintmax_t>(m.cols)))
    FailFile(p, "truncated .npy data: {} bytes for shape {} of {}-byte values", data_bytes, *shape_text, item);
  std::vector<char> raw(count * item);
  in.read(raw.data(), static_cast<std::streamsize>(raw.size()));
  if (static_cast<std::size_t>(in.gcount()) != raw.size())
    FailFile(p, "truncated .npy data: {} of {} bytes for shape {}", in.gcount(), raw.size(), *shape_text);
  m.data.resize(count);
  for (std::size_t i = 0; i < count; ++i) {
    if (item == 4) {
      float v;
      std::memcpy(&v, raw.data() + i * 4, 4);
      m.data[i] = swap ? ByteSwapped(v) : v;
    } else {
      double v;
      std::memcpy(&v, raw.data() + i * 8, 8);
      m.data[i] = swap ? ByteSwapped(v) : v;
    }
  }
  return m;
}

// Writes rows x cols values; `vector` writes the shape (cols,) of a 1-row matrix.
void WriteNpyArray(const std::filesystem::path& path, const NpyMatrix& matrix, bool float32, bool vector) {
  SATSPLAT_CHECK(static_cast<std::int64_t>(matrix.data.size()) == matrix.rows * matrix.cols,
                 "{} values for a {} x {} matrix", matrix.data.size(), matrix.rows, matrix.cols);
  static_assert(std::endian::native == std::endian::little, "WriteNpyMatrix writes native little-endian values");
  const std::string shape = vector ? std::to_string(matrix.cols) + ","
                                   : std::to_string(matrix.rows) + ", " + std::to_string(matrix.cols);
  std::string dict = "{'descr': '" + std::string(float32 ? "<f4" : "<f8") +
                     "', 'fortran_order': False, 'shape': (" + shape + "), }";
  const std::size_t prefix = kMagic.size() + 2 + 2;
  std::size_t total = prefix + dict.size() + 1;  // + the newline
  const std::size_t padded = (total + kHeaderAlignment - 1) / kHeaderAlignment * kHeaderAlignment;
  dict.append(padded - total, ' ');
  dict += '\n';
  std::string bytes(kMagic.begin(), kMagic.end());
  bytes += '\x01';
  bytes += '\x00';
  bytes += static_cast<char>(dict.size() & 0xff);
  bytes += static_cast<char>((dict.size() >> 8) & 0xff);
  bytes += dict;
  for (const double v : matrix.data) {
    if (float32) {
      const float f = static_cast<float>(v);
      bytes.append(reinterpret_cast<const char*>(&f), 4);
    } else {
      bytes.append(reinterpret_cast<const char*>(&v), 8);
    }
  }
  WriteAtomically(path, [&](const std::filesystem::path& tmp) {
    std::ofstream out(tmp, std::ios::binary);
    out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
    if (!out) FailFile(tmp.string(), "cannot write the .npy file");
  });
}

}  // namespace

NpyMatrix ReadNpyMatrix(const std::filesystem::path& path) { return ReadNpyArray(path, /*vector=*/false); }

void WriteNpyMatrix(const std::filesystem::path& path, const NpyMatrix& matrix, bool float32) {
  WriteNpyArray(path, matrix, float32, /*vector=*/false);
}

std::vector<float> ReadNpyVector(const std::filesystem::path& path) {
  const NpyMatrix m = ReadNpyArray(path, /*vector=*/true);
  return std::vector<float>(m.data.begin(), m.data.end());
}

void WriteNpyVector(const std::filesystem::path& path, const std::vector<float>& values) {
  NpyMatrix m;
  m.rows = 1;
  m.cols = std::int64_t(values.size());
  m.data.assign(values.begin(), values.end());
  WriteNpyArray(path, m, /*float32=*/true, /*vector=*/true);
}

}  // namespace satsplat::io
