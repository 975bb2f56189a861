#include "eval/lpips.h"

#include <gtest/gtest.h>

#include <cmath>
#include <fstream>

#include "eval/image_eval.h"
#include "image_files.h"
#include "io/npy.h"
#include "test_main.h"
#include "util/error.h"
#include "util/memory.h"
#include "util/rng.h"

namespace satsplat::eval {
namespace {
namespace fs = std::filesystem;
using testing::FreshImageDir;
using testing::TextureImage;

ConvLayer RandomLayer(int out, int in, int kernel, int stride, int pad, Rng& rng) {
  ConvLayer c{out, in, kernel, stride, pad, Eigen::MatrixXf(out, in * kernel * kernel), Eigen::VectorXf(out)};
  const double s = std::sqrt(2.0 / (in * kernel * kernel));
  for (Eigen::Index i = 0; i < c.weight.size(); ++i) c.weight.data()[i] = static_cast<float>(rng.Normal(0, s));
  for (int o = 0; o < out; ++o) c.bias(o) = static_cast<float>(rng.Normal(0, 0.1));
  return c;
}

LpipsNet RandomNet(std::uint64_t seed) {
  Rng rng(seed);
  LpipsNet net;
  for (int k = 0; k < kLpipsLayers; ++k) {
    const ConvShape& s = kAlexNetConvs[k];
    net.conv[k] = RandomLayer(s.out, s.in, s.kernel, s.stride, s.pad, rng);
    net.lin[k].resize(s.out);
    for (int c = 0; c < s.out; ++c) net.lin[k](c) = static_cast<float>(rng.Uniform(0, 1));
  }
  return net;
}

FeatureMap RandomMap(int channels, int height, int width, Rng& rng) {
  FeatureMap m{channels, height, width, {}};
  for (int i = 0; i < channels * height * width; ++i) m.data.push_back(static_cast<float>(rng.Normal(0, 1)));
  return m;
}

void ExpectMapsNear(const FeatureMap& a, const FeatureMap& b, double tolerance) {
  ASSERT_EQ(a.channels, b.channels);
  ASSERT_EQ(a.height, b.height);
  ASSERT_EQ(a.width, b.width);
  double worst = 0, scale = 0;
  for (std::size_t i = 0; i < a.data.size(); ++i) {
    worst = std::max(worst, static_cast<double>(std::abs(a.data[i] - b.data[i])));
    scale = std::max(scale, static_cast<double>(std::abs(b.data[i])));
  }
  EXPECT_LE(worst, tolerance * std::max(1.0, scale));
}

io::Image Noisy(const io::Image& image, double sigma, std::uint64_t seed) {
  Rng rng(seed);
  io::Image out = image;
  for (float& v : out.data) v = static_cast<float>(std::clamp(v + rng.Normal(0, sigma), 0.0, 1.0));
  return out;
}

// The fast convolution against the plain loops, at AlexNet's strides, paddings and kernel sizes, with the
// im2col buffer forced into blocks of one and of several rows.
TEST(Lpips, FastConvolutionEqualsThePlainReference) {
  Rng rng(11);
  struct Case {
    int out, in, kernel, stride, pad, height, width;
  };
  for (const Case& c : {Case{8, 3, 11, 4, 2, 41, 37}, Case{6, 5, 5, 1, 2, 13, 17}, Case{7, 4, 3, 1, 1, 9, 12},
                        Case{3, 2, 3, 2, 0, 8, 8}}) {
    const ConvLayer layer = RandomLayer(c.out, c.in, c.kernel, c.stride, c.pad, rng);
    const FeatureMap in = RandomMap(c.in, c.height, c.width, rng);
    const FeatureMap want = Conv2dReluReference(in, layer);
    const std::int64_t taps = std::int64_t{c.in} * c.kernel * c.kernel;
    for (const std::int64_t buffer : {kLpipsIm2colMaxFloats, taps * want.width, taps * want.width * 3 + 1}) {
      SCOPED_TRACE(::testing::Message() << "kernel " << c.kernel << " buffer " << buffer);
      ExpectMapsNear(Conv2dRelu(in, layer, buffer), want, 1e-5);
    }
  }
}

TEST(Lpips, MaxPoolTakesTheLargestOfEachThreeByThreeWindowEverySecondPixel) {
  FeatureMap in{1, 5, 7, {}};
  for (int i = 0; i < 35; ++i) in.data.push_back(static_cast<float>((i * 17) % 23));
  const FeatureMap out = MaxPool(in);
  ASSERT_EQ(out.height, 2);
  ASSERT_EQ(out.width, 3);
  for (int y = 0; y < 2; ++y)
    for (int x = 0; x < 3; ++x) {
      float m = -1;
      for (int dy = 0; dy < 3; ++dy)
        for (int dx = 0; dx < 3; ++dx) m = std::max(m, in.at(0, 2 * y + dy, 2 * x + dx));
      EXPECT_EQ(out.at(0, y, x), m);
    }
}

// Eq. 1 by hand on two 2-channel, 1 x 2 maps in every layer: unit-normalised channel vectors, the weighted
// squared difference, the mean over positions, the sum over layers.
TEST(Lpips, DistanceFromFeaturesIsEquationOneByHand) {
  LpipsNet net;
  std::array<FeatureMap, kLpipsLayers> a, b;
  double want = 0;
  for (int l = 0; l < kLpipsLayers; ++l) {
    net.lin[l].resize(2);
    net.lin[l] << 0.5f + static_cast<float>(l), 2.0f;
    // position 0: a = (3, 4), b = (1, 0); position 1: a = (0, 2), b = (0, 5)
    a[l] = FeatureMap{2, 1, 2, {3.f, 0.f, 4.f, 2.f}};
    b[l] = FeatureMap{2, 1, 2, {1.f, 0.f, 0.f, 5.f}};
    const double p0 = net.lin[l](0) * std::pow(0.6 - 1.0, 2) + net.lin[l](1) * std::pow(0.8 - 0.0, 2);
    const double p1 = 0.0;  // both (0, 1) once normalised
    want += (p0 + p1) / 2;
  }
  EXPECT_NEAR(LpipsFromFeatures(net, a, b, {}, 2, 1), want, 1e-6);
  // Only the first position's input pixel valid: the mean is over that position alone.
  double want_first = 0;
  for (int l = 0; l < kLpipsLayers; ++l) {
    want_first += net.lin[l](0) * std::pow(0.6 - 1.0, 2) + net.lin[l](1) * std::pow(0.8, 2);
  }
  EXPECT_NEAR(LpipsFromFeatures(net, a, b, PixelMask{1, 0}, 2, 1), want_first, 1e-6);
}

TEST(Lpips, ZeroForIdenticalImagesSymmetricAndGrowingWithNoise) {
  const LpipsNet net = RandomNet(5);
  const io::Image img = TextureImage(48, 40, 3, 2);
  EXPECT_NEAR(Lpips(net, img, img), 0.0, 1e-12);
  const io::Image small = Noisy(img, 0.02, 1), large = Noisy(img, 0.2, 1);
  const double d_small = Lpips(net, small, img), d_large = Lpips(net, large, img);
  EXPECT_GT(d_small, 0.0);
  EXPECT_GT(d_large, d_small);
  EXPECT_NEAR(Lpips(net, img, large), d_large, 1e-9 * d_large);
}

TEST(Lpips, GreyImagesAreTheirRgbRepeated) {
  const LpipsNet net = RandomNet(6);
  const io::Image grey = TextureImage(40, 36, 1, 4), noisy = Noisy(grey, 0.1, 2);
  auto rgb = [](const io::Image& g) {
    io::Image out(g.width, g.height, 3);
    for (int b = 0; b < 3; ++b) std::copy(g.data.begin(), g.data.end(), out.plane(b));
    return out;
  };
  EXPECT_NEAR(Lpips(net, grey, noisy), Lpips(net, rgb(grey), rgb(noisy)), 1e-9);
}

// Pixels outside the mask are grey in both images, and only positions over valid pixels are averaged: a
// difference confined to the masked half counts far less than unmasked, and a full mask is no mask.
TEST(Lpips, MaskedPixelsBarelyCount) {
  const LpipsNet net = RandomNet(8);
  const io::Image img = TextureImage(64, 64, 3, 3);
  io::Image changed = img;
  for (int b = 0; b < 3; ++b)
    for (int y = 0; y < 64; ++y)
      for (int x = 0; x < 32; ++x) changed.at(b, y, x) = 1.0f - img.at(b, y, x);
  PixelMask right(64 * 64, 0);
  for (int y = 0; y < 64; ++y)
    for (int x = 40; x < 64; ++x) right[y * 64 + x] = 1;
  const double unmasked = Lpips(net, changed, img);
  EXPECT_LT(Lpips(net, changed, img, right), 0.25 * unmasked);
  EXPECT_DOUBLE_EQ(Lpips(net, changed, img, PixelMask(64 * 64, 1)), unmasked);
}

TEST(Lpips, RefusesTooSmallImagesAndOtherBandCounts) {
  const LpipsNet net = RandomNet(9);
  const io::Image tiny = TextureImage(kLpipsMinSidePx - 1, 40, 3, 1);
  EXPECT_THROW(Lpips(net, tiny, tiny), Error);
  const io::Image smallest = TextureImage(kLpipsMinSidePx, kLpipsMinSidePx, 3, 1);
  EXPECT_NEAR(Lpips(net, smallest, smallest), 0.0, 1e-12);
  const io::Image two(40, 40, 2, 0.5f);
  EXPECT_THROW(Lpips(net, two, two), Error);
}

// eval images with --lpips checks LPIPS's working memory against the allocation budget before it allocates,
// naming the image.
TEST(Lpips, AnImageWhoseFeaturesExceedTheBudgetIsRefusedNamingIt) {
  const fs::path dir = FreshImageDir("lpips_budget");
  fs::create_directories(dir / "pred");
  fs::create_directories(dir / "ref");
  const io::Image img = TextureImage(64, 64, 3, 1);
  testing::WritePngImage(dir / "pred" / "a.png", img);
  testing::WritePngImage(dir / "ref" / "a.png", img);
  SaveLpipsNet(dir / "weights", RandomNet(3));
  ImageEvalInputs in = FolderPair(dir / "pred", dir / "ref");
  in.lpips_weights = dir / "weights";
  const std::size_t before = AllocationBudgetBytes();
  SetAllocationBudgetBytes(static_cast<std::size_t>(LpipsWorkingBytes(64, 64)) - 1);
  try {
    EvaluateImageFolders(in);
    ADD_FAILURE() << "no error";
  } catch (const FileError& e) {
    EXPECT_EQ(e.path(), (dir / "pred" / "a.png").string());
    EXPECT_NE(std::string(e.what()).find("LPIPS needs"), std::string::npos) << e.what();
  }
  SetAllocationBudgetBytes(before);
  EXPECT_EQ(EvaluateImageFolders(in).images.size(), 1u);
}

TEST(Lpips, WeightsFolderRoundTripsAndBadFoldersNameTheFile) {
  const fs::path dir = FreshImageDir("lpips_weights");
  const LpipsNet net = RandomNet(10);
  SaveLpipsNet(dir / "ok", net);
  const LpipsNet back = LoadLpipsNet(dir / "ok");
  for (int k = 0; k < kLpipsLayers; ++k) {
    EXPECT_EQ(back.conv[k].weight, net.conv[k].weight);
    EXPECT_EQ(back.conv[k].bias, net.conv[k].bias);
    EXPECT_EQ(back.lin[k], net.lin[k]);
  }
  auto message = [](const fs::path& folder) {
    try {
      LoadLpipsNet(folder);
    } catch (const FileError& e) {
      return std::string(e.what());
    }
    return std::string("no FileError");
  };
  EXPECT_NE(message(dir / "absent").find("not a folder"), std::string::npos);

  SaveLpipsNet(dir / "missing", net);
  fs::remove(dir / "missing" / "conv3_bias.npy");
  EXPECT_NE(message(dir / "missing").find("conv3_bias.npy: missing"), std::string::npos);

  SaveLpipsNet(dir / "shape", net);
  io::WriteNpyMatrix(dir / "shape" / "lin2.npy", io::NpyMatrix{1, 3, {1, 2, 3}}, true);
  EXPECT_NE(message(dir / "shape").find("lin2.npy: is 1 x 3, AlexNet's LPIPS needs 1 x 192"), std::string::npos);

  LpipsNet negative = net;
  negative.lin[0](5) = -0.1f;
  SaveLpipsNet(dir / "negative", negative);
  EXPECT_NE(message(dir / "negative").find("lin1.npy: has a negative channel weight"), std::string::npos);

  SaveLpipsNet(dir / "version", net);
  std::ofstream(dir / "version" / "lpips.json") << R"({"format": "satsplat-lpips", "version": 2, "net": "alex"})";
  EXPECT_NE(message(dir / "version").find("is version 2"), std::string::npos);

  fs::create_directories(dir / "empty");
  EXPECT_NE(message(dir / "empty").find("lpips.json: missing"), std::string::npos);
}

}  // namespace
}  // namespace satsplat::eval
