#pragma once
// LPIPS (Zhang, Isola, Efros, Shechtman & Wang 2018, "The unreasonable effectiveness of deep features as a
// perceptual metric", eq. 1), version 0.1 with the AlexNet backbone: the distance the authors' `lpips` package
// computes by default (`lpips.LPIPS(net='alex')`), the one the paper's tables report (section "Evaluation
// metrics"). satsplat computes it in C++ from a weights folder (docs/eval.md, "LPIPS"):
//
//   d(x, y) = sum_l mean_{h,w} sum_c w_{l,c} (f^l_{c,h,w}(x) / |f^l_{:,h,w}(x)| - (same for y))^2
//
// where f^l are the ReLU outputs of AlexNet's five convolutions (torchvision's layout: conv 11/4/2 -> 64, max pool
// 3/2, conv 5/1/2 -> 192, max pool 3/2, conv 3/1/1 -> 384, 256, 256), each unit-normalised over its channels, and
// w_l the non-negative per-channel weights LPIPS learned on human judgements. The input on [0, 1] is mapped to
// [-1, 1] and through the package's ScalingLayer. Grey images are repeated to three channels.
//
// Masks (not in LPIPS itself): invalid pixels are set to mid-grey in both images and each layer's mean is taken
// over the positions whose nearest input pixel is valid; with every pixel valid the distance is the package's.
//
// The convolution has a fast path (im2col + Eigen GEMM, in blocks of output rows) and a plain reference
// (Conv2dReluReference, loops in double) that tests/eval/lpips_test.cc compares it with; tests/eval's
// LpipsAgainstTorch compares the whole distance with PyTorch's functional convolution.

#include <Eigen/Core>
#include <array>
#include <cstdint>
#include <filesystem>
#include <vector>

#include "eval/image_metrics.h"
#include "io/raster.h"

namespace satsplat::eval {

inline constexpr int kLpipsLayers = 5;

// The lpips package's ScalingLayer (lpips/pretrained_networks.py and lpips.py): per RGB channel
// (x - shift) / scale for x on [-1, 1].
inline constexpr std::array<double, 3> kLpipsShift = {-0.030, -0.088, -0.188};
inline constexpr std::array<double, 3> kLpipsScale = {0.458, 0.448, 0.450};
// The package's normalize_tensor: f / (sqrt(sum_c f^2) + eps).
inline constexpr double kLpipsNormEps = 1e-10;
// AlexNet's max pools: 3 x 3 windows, stride 2, no padding (floor).
inline constexpr int kLpipsPoolSize = 3;
inline constexpr int kLpipsPoolStride = 2;
// The smallest side that leaves every layer at least one position (conv1 7 px after both pools need 31 px).
inline constexpr int kLpipsMinSidePx = 31;
// The fast convolution's im2col buffer is at most this many floats (64 MiB); larger outputs go in row blocks.
inline constexpr std::int64_t kLpipsIm2colMaxFloats = std::int64_t{16} << 20;

// One convolution: out x in x kernel x kernel weights (stored out x (in * kernel * kernel), PyTorch's OIHW order
// flattened), a bias per output channel, stride and zero padding.
struct ConvLayer {
  int out = 0, in = 0, kernel = 0, stride = 1, pad = 0;
  Eigen::MatrixXf weight;  // out x (in * kernel * kernel)
  Eigen::VectorXf bias;    // out
};

// AlexNet's convolutions (torchvision.models.alexnet().features, indices 0, 3, 6, 8, 10).
struct ConvShape {
  int out, in, kernel, stride, pad;
};
inline constexpr std::array<ConvShape, kLpipsLayers> kAlexNetConvs = {
    {{64, 3, 11, 4, 2}, {192, 64, 5, 1, 2}, {384, 192, 3, 1, 1}, {256, 384, 3, 1, 1}, {256, 256, 3, 1, 1}}};

struct LpipsNet {
  std::array<ConvLayer, kLpipsLayers> conv;
  std::array<Eigen::VectorXf, kLpipsLayers> lin;  // the learned channel weights w_l (>= 0), one per channel
};

// The weights folder (docs/eval.md, "LPIPS"; `python -m satsplat_worker.lpips_weights` writes it from the
// torchvision AlexNet and lpips v0.1 checkpoints): lpips.json {"format": "satsplat-lpips", "version": 1,
// "net": "alex"}, convK_weight.npy (out x in*k*k), convK_bias.npy (1 x out) and linK.npy (1 x channels) for
// K = 1..5, float32 or float64. Throws FileError naming the file that is missing, of the wrong shape, or holds a
// non-finite value or a negative channel weight.
LpipsNet LoadLpipsNet(const std::filesystem::path& dir);
// Writes the folder (atomically per file); for tests, which build random-weight nets.
void SaveLpipsNet(const std::filesystem::path& dir, const LpipsNet& net);

// A feature map: channels x height x width, channel after channel, each row-major.
struct FeatureMap {
  int channels = 0, height = 0, width = 0;
  std::vector<float> data;
  float at(int c, int y, int x) const { return data[(static_cast<std::size_t>(c) * height + y) * width + x]; }
};

// ReLU(conv(in)): the fast path (its im2col buffer at most `max_buffer_floats`, rows of output in blocks) and its
// plain reference.
FeatureMap Conv2dRelu(const FeatureMap& in, const ConvLayer& layer,
                      std::int64_t max_buffer_floats = kLpipsIm2colMaxFloats);
FeatureMap Conv2dReluReference(const FeatureMap& in, const ConvLayer& layer);
FeatureMap MaxPool(const FeatureMap& in);

// The network's input: an image on [0, 1] (1 or 3 bands) mapped to [-1, 1] and scaled; pixels outside `valid`
// (when not empty) are mid-grey. Throws Error for other band counts or a side under kLpipsMinSidePx.
FeatureMap LpipsInput(const io::Image& image, const PixelMask& valid);
// The five ReLU outputs.
std::array<FeatureMap, kLpipsLayers> AlexNetFeatures(const LpipsNet& net, const FeatureMap& input);

// Eq. 1 from the two images' features; `valid` (width x height of the input, empty = all) picks the positions.
double LpipsFromFeatures(const LpipsNet& net, const std::array<FeatureMap, kLpipsLayers>& a,
                         const std::array<FeatureMap, kLpipsLayers>& b, const PixelMask& valid, int width,
                         int height);

// The memory Lpips holds for a width x height pair: both images' input and five feature maps (about 42 bytes a
// pixel each) and the largest im2col buffer; what callers check against the allocation budget (util/memory.h).
double LpipsWorkingBytes(int width, int height);

// LPIPS between two images of the same size on [0, 1]; lower is more alike, 0 for identical images.
double Lpips(const LpipsNet& net, const io::Image& pred, const io::Image& ref, const PixelMask& valid = {});

}  // namespace satsplat::eval
