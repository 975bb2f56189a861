#include "eval/lpips.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <nlohmann/json.hpp>

#include "io/npy.h"
#include "util/atomic_file.h"
#include "util/error.h"

namespace satsplat::eval {
namespace fs = std::filesystem;

namespace {

constexpr const char* kManifest = "lpips.json";
constexpr const char* kFormatName = "satsplat-lpips";
constexpr int kFormatVersion = 1;

int OutSize(int in, int kernel, int stride, int pad) { return (in + 2 * pad - kernel) / stride + 1; }

io::NpyMatrix ReadShaped(const fs::path& path, std::int64_t rows, std::int64_t cols) {
  if (!fs::is_regular_file(path)) FailFile(path.string(), "missing from the LPIPS weights folder");
  io::NpyMatrix m = io::ReadNpyMatrix(path);
  if (m.rows != rows || m.cols != cols) {
    FailFile(path.string(), "is {} x {}, AlexNet's LPIPS needs {} x {}", m.rows, m.cols, rows, cols);
  }
  for (const double v : m.data) {
    if (!std::isfinite(v)) FailFile(path.string(), "holds a non-finite value");
  }
  return m;
}

Eigen::VectorXf VectorOf(const io::NpyMatrix& m) {
  Eigen::VectorXf v(m.cols);
  for (std::int64_t i = 0; i < m.cols; ++i) v(i) = static_cast<float>(m.data[static_cast<std::size_t>(i)]);
  return v;
}

io::NpyMatrix RowOf(const Eigen::VectorXf& v) {
  io::NpyMatrix m{1, v.size(), {}};
  for (Eigen::Index i = 0; i < v.size(); ++i) m.data.push_back(v(i));
  return m;
}

void CheckLayer(const FeatureMap& in, const ConvLayer& layer);

// The output map of `layer` on `in`, sized, zero-filled.
FeatureMap OutputOf(const FeatureMap& in, const ConvLayer& layer) {
  CheckLayer(in, layer);
  FeatureMap out;
  out.channels = layer.out;
  out.height = OutSize(in.height, layer.kernel, layer.stride, layer.pad);
  out.width = OutSize(in.width, layer.kernel, layer.stride, layer.pad);
  out.data.assign(static_cast<std::size_t>(out.channels) * out.height * out.width, 0.0f);
  return out;
}

void CheckLayer(const FeatureMap& in, const ConvLayer& layer) {
  SATSPLAT_CHECK(in.channels == layer.in, "the layer takes {} channels, the input has {}", layer.in, in.channels);
  SATSPLAT_CHECK(layer.weight.rows() == layer.out && layer.weight.cols() == layer.in * layer.kernel * layer.kernel,
                 "weights are {} x {}", layer.weight.rows(), layer.weight.cols());
  SATSPLAT_CHECK(OutSize(in.height, layer.kernel, layer.stride, layer.pad) >= 1 &&
                     OutSize(in.width, layer.kernel, layer.stride, layer.pad) >= 1,
                 "a {} x {} input is smaller than the {} px kernel", in.width, in.height, layer.kernel);
}

}  // namespace

LpipsNet LoadLpipsNet(const fs::path& dir) {
  if (!fs::is_directory(dir)) FailFile(dir.string(), "not a folder (the LPIPS weights, docs/eval.md \"LPIPS\")");
  const fs::path manifest = dir / kManifest;
  if (!fs::is_regular_file(manifest)) {
    FailFile(manifest.string(), "missing: not an LPIPS weights folder (python -m satsplat_worker.lpips_weights)");
  }
  nlohmann::json j;
  try {
    j = nlohmann::json::parse(ReadTextFile(manifest));
  } catch (const nlohmann::json::exception& e) {
    FailFile(manifest.string(), "not valid JSON ({})", e.what());
  }
  if (!j.is_object() || j.value("format", "") != kFormatName || !j.contains("version") ||
      !j["version"].is_number_integer()) {
    FailFile(manifest.string(), "is not a {} manifest (format, version)", kFormatName);
  }
  if (j["version"].get<int>() != kFormatVersion) {
    FailFile(manifest.string(), "is version {}; this satsplat reads version {}", j["version"].get<int>(),
             kFormatVersion);
  }
  if (j.value("net", "") != "alex") FailFile(manifest.string(), "net must be \"alex\" (the only backbone read)");

  LpipsNet net;
  for (int k = 0; k < kLpipsLayers; ++k) {
    const ConvShape& s = kAlexNetConvs[k];
    ConvLayer& c = net.conv[k];
    c.out = s.out;
    c.in = s.in;
    c.kernel = s.kernel;
    c.stride = s.stride;
    c.pad = s.pad;
    const std::int64_t cols = std::int64_t{s.in} * s.kernel * s.kernel;
    const io::NpyMatrix w = ReadShaped(dir / fmt::format("conv{}_weight.npy", k + 1), s.out, cols);
    c.weight.resize(s.out, cols);
    for (int r = 0; r < s.out; ++r)
      for (std::int64_t q = 0; q < cols; ++q) c.weight(r, q) = static_cast<float>(w.at(r, q));
    c.bias = VectorOf(ReadShaped(dir / fmt::format("conv{}_bias.npy", k + 1), 1, s.out));
    const fs::path lin_path = dir / fmt::format("lin{}.npy", k + 1);
    net.lin[k] = VectorOf(ReadShaped(lin_path, 1, s.out));
    if ((net.lin[k].array() < 0.0f).any()) FailFile(lin_path.string(), "has a negative channel weight");
  }
  return net;
}

void SaveLpipsNet(const fs::path& dir, const LpipsNet& net) {
  fs::create_directories(dir);
  for (int k = 0; k < kLpipsLayers; ++k) {
    const ConvLayer& c = net.conv[k];
    io::NpyMatrix w{c.weight.rows(), c.weight.cols(), {}};
    for (Eigen::Index r = 0; r < c.weight.rows(); ++r)
      for (Eigen::Index q = 0; q < c.weight.cols(); ++q) w.data.push_back(c.weight(r, q));
    io::WriteNpyMatrix(dir / fmt::format("conv{}_weight.npy", k + 1), w, true);
    io::WriteNpyMatrix(dir / fmt::format("conv{}_bias.npy", k + 1), RowOf(c.bias), true);
    io::WriteNpyMatrix(dir / fmt::format("lin{}.npy", k + 1), RowOf(net.lin[k]), true);
  }
  const nlohmann::json manifest = {{"format", kFormatName}, {"version", kFormatVersion}, {"net", "alex"}};
  WriteTextAtomically(dir / kManifest, manifest.dump(2) + "\n");
}

FeatureMap Conv2dRelu(const FeatureMap& in, const ConvLayer& layer, std::int64_t max_buffer_floats) {
  FeatureMap out = OutputOf(in, layer);
  const int k = layer.kernel, s = layer.stride, p = layer.pad;
  const std::int64_t taps = std::int64_t{layer.in} * k * k;
  // Output rows per block, so the im2col buffer (taps x rows * width) stays under max_buffer_floats.
  const int block_rows =
      static_cast<int>(std::clamp<std::int64_t>(max_buffer_floats / (taps * out.width), 1, out.height));
  Eigen::MatrixXf columns(taps, static_cast<Eigen::Index>(block_rows) * out.width);
  Eigen::MatrixXf product;
  for (int y0 = 0; y0 < out.height; y0 += block_rows) {
    const int rows = std::min(block_rows, out.height - y0);
    const Eigen::Index n = static_cast<Eigen::Index>(rows) * out.width;
    // Row (c, ky, kx) of the buffer, column (y, x): the input under tap (ky, kx) of output (y, x), 0 in the pad.
#pragma omp parallel for schedule(static)
    for (int c = 0; c < layer.in; ++c) {
      for (int ky = 0; ky < k; ++ky)
        for (int kx = 0; kx < k; ++kx) {
          const Eigen::Index row = (static_cast<Eigen::Index>(c) * k + ky) * k + kx;
          for (int y = 0; y < rows; ++y) {
            const int iy = (y0 + y) * s - p + ky;
            for (int x = 0; x < out.width; ++x) {
              const int ix = x * s - p + kx;
              const bool inside = iy >= 0 && iy < in.height && ix >= 0 && ix < in.width;
              columns(row, static_cast<Eigen::Index>(y) * out.width + x) = inside ? in.at(c, iy, ix) : 0.0f;
            }
          }
        }
    }
    product.noalias() = layer.weight * columns.leftCols(n);
    for (int o = 0; o < layer.out; ++o) {
      float* dst = out.data.data() + (static_cast<std::size_t>(o) * out.height + y0) * out.width;
      for (Eigen::Index i = 0; i < n; ++i) dst[i] = std::max(0.0f, product(o, i) + layer.bias(o));
    }
  }
  return out;
}

FeatureMap Conv2dReluReference(const FeatureMap& in, const ConvLayer& layer) {
  FeatureMap out = OutputOf(in, layer);
  const int k = layer.kernel, s = layer.stride, p = layer.pad;
  for (int o = 0; o < layer.out; ++o)
    for (int y = 0; y < out.height; ++y)
      for (int x = 0; x < out.width; ++x) {
        double sum = layer.bias(o);
        for (int c = 0; c < layer.in; ++c)
          for (int ky = 0; ky < k; ++ky)
            for (int kx = 0; kx < k; ++kx) {
              const int iy = y * s - p + ky, ix = x * s - p + kx;
              if (iy < 0 || iy >= in.height || ix < 0 || ix >= in.width) continue;
              sum += static_cast<double>(layer.weight(o, (c * k + ky) * k + kx)) * in.at(c, iy, ix);
            }
        out.data[(static_cast<std::size_t>(o) * out.height + y) * out.width + x] =
            static_cast<float>(std::max(0.0, sum));
      }
  return out;
}

FeatureMap MaxPool(const FeatureMap& in) {
  SATSPLAT_CHECK(in.height >= kLpipsPoolSize && in.width >= kLpipsPoolSize,
                 "a {} x {} map is smaller than the pool", in.width, in.height);
  FeatureMap out;
  out.channels = in.channels;
  out.height = OutSize(in.height, kLpipsPoolSize, kLpipsPoolStride, 0);
  out.width = OutSize(in.width, kLpipsPoolSize, kLpipsPoolStride, 0);
  out.data.resize(static_cast<std::size_t>(out.channels) * out.height * out.width);
  for (int c = 0; c < in.channels; ++c)
    for (int y = 0; y < out.height; ++y)
      for (int x = 0; x < out.width; ++x) {
        float m = in.at(c, y * kLpipsPoolStride, x * kLpipsPoolStride);
        for (int dy = 0; dy < kLpipsPoolSize; ++dy)
          for (int dx = 0; dx < kLpipsPoolSize; ++dx)
            m = std::max(m, in.at(c, y * kLpipsPoolStride + dy, x * kLpipsPoolStride + dx));
        out.data[(static_cast<std::size_t>(c) * out.height + y) * out.width + x] = m;
      }
  return out;
}

FeatureMap LpipsInput(const io::Image& image, const PixelMask& valid) {
  if (image.bands != 1 && image.bands != 3) {
    Fail("LPIPS takes grey or RGB images; this one has {} bands", image.bands);
  }
  if (image.width < kLpipsMinSidePx || image.height < kLpipsMinSidePx) {
    Fail("LPIPS needs images of at least {} x {} px (AlexNet's receptive field); this one is {} x {}",
         kLpipsMinSidePx, kLpipsMinSidePx, image.width, image.height);
  }
  const std::size_t n = static_cast<std::size_t>(image.width) * image.height;
  SATSPLAT_CHECK(valid.empty() || valid.size() == n, "mask of {} pixels for {}", valid.size(), n);
  FeatureMap in{3, image.height, image.width, std::vector<float>(3 * n)};
  for (int c = 0; c < 3; ++c) {
    const float* src = image.plane(image.bands == 1 ? 0 : c);
    float* dst = in.data.data() + c * n;
    for (std::size_t i = 0; i < n; ++i) {
      const double v = (valid.empty() || valid[i]) ? src[i] : 0.5;
      dst[i] = static_cast<float>((2.0 * v - 1.0 - kLpipsShift[c]) / kLpipsScale[c]);
    }
  }
  return in;
}

std::array<FeatureMap, kLpipsLayers> AlexNetFeatures(const LpipsNet& net, const FeatureMap& input) {
  std::array<FeatureMap, kLpipsLayers> f;
  f[0] = Conv2dRelu(input, net.conv[0]);
  f[1] = Conv2dRelu(MaxPool(f[0]), net.conv[1]);
  f[2] = Conv2dRelu(MaxPool(f[1]), net.conv[2]);
  f[3] = Conv2dRelu(f[2], net.conv[3]);
  f[4] = Conv2dRelu(f[3], net.conv[4]);
  return f;
}

double LpipsFromFeatures(const LpipsNet& net, const std::array<FeatureMap, kLpipsLayers>& a,
                         const std::array<FeatureMap, kLpipsLayers>& b, const PixelMask& valid, int width,
                         int height) {
  double total = 0;
  for (int l = 0; l < kLpipsLayers; ++l) {
    const FeatureMap &fa = a[l], &fb = b[l];
    SATSPLAT_CHECK(fa.channels == fb.channels && fa.height == fb.height && fa.width == fb.width &&
                       fa.channels == net.lin[l].size(),
                   "layer {}: features of different shapes", l + 1);
    const std::size_t plane = static_cast<std::size_t>(fa.height) * fa.width;
    double sum = 0;
    std::int64_t used = 0;
    for (int y = 0; y < fa.height; ++y)
      for (int x = 0; x < fa.width; ++x) {
        if (!valid.empty()) {
          // The input pixel nearest this position's centre, the layer's grid stretched over the image.
          const int iy = std::min(height - 1, static_cast<int>((y + 0.5) * height / fa.height));
          const int ix = std::min(width - 1, static_cast<int>((x + 0.5) * width / fa.width));
          if (!valid[static_cast<std::size_t>(iy) * width + ix]) continue;
        }
        const std::size_t at = static_cast<std::size_t>(y) * fa.width + x;
        double na = 0, nb = 0;
        for (int c = 0; c < fa.channels; ++c) {
          const double va = fa.data[c * plane + at], vb = fb.data[c * plane + at];
          na += va * va;
          nb += vb * vb;
        }
        const double sa = 1.0 / (std::sqrt(na) + kLpipsNormEps), sb = 1.0 / (std::sqrt(nb) + kLpipsNormEps);
        double d = 0;
        for (int c = 0; c < fa.channels; ++c) {
          const double diff = fa.data[c * plane + at] * sa - fb.data[c * plane + at] * sb;
          d += net.lin[l](c) * diff * diff;
        }
        sum += d;
        ++used;
      }
    if (used > 0) total += sum / static_cast<double>(used);
  }
  return total;
}

double LpipsWorkingBytes(int width, int height) {
  const double pixels = double(width) * double(height);
  // Per image: the 3-channel input, conv1 (64 channels at 1/4 the side), conv2 (192 at 1/8), conv3-5
  // (384 + 256 + 256 at 1/16), as floats.
  const double floats_per_image = pixels * (3.0 + 64.0 / 16 + 192.0 / 64 + (384.0 + 256 + 256) / 256);
  return 2 * floats_per_image * sizeof(float) + double(kLpipsIm2colMaxFloats) * sizeof(float);
}

double Lpips(const LpipsNet& net, const io::Image& pred, const io::Image& ref, const PixelMask& valid) {
  SATSPLAT_CHECK(pred.width == ref.width && pred.height == ref.height && pred.bands == ref.bands,
                 "LPIPS of a {} x {} x {} and a {} x {} x {} image", pred.width, pred.height, pred.bands,
                 ref.width, ref.height, ref.bands);
  const auto fa = AlexNetFeatures(net, LpipsInput(pred, valid));
  const auto fb = AlexNetFeatures(net, LpipsInput(ref, valid));
  return LpipsFromFeatures(net, fa, fb, valid, pred.width, pred.height);
}

}  // namespace satsplat::eval
