#include "worker/backends.h"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>

#include "worker/files.h"

namespace satsplat::worker {
namespace {

// A 48 x 40 scene: a smooth ground with a dark, sharp-edged shadow rectangle (the layout refinement must keep).
io::Image ShadowScene(int bands) {
  io::Image im(48, 40, bands, 1.0f);
  for (int r = 0; r < im.height; ++r) {
    for (int c = 0; c < im.width; ++c) {
      const bool shadow = c >= 16 && c < 32 && r >= 12 && r < 28;
      for (int b = 0; b < kRgbBands; ++b)
        im.at(b, r, c) = shadow ? 0.15f + 0.02f * static_cast<float>(b)
                                : 0.55f + 0.1f * static_cast<float>(b) + 0.002f * static_cast<float>(c);
    }
  }
  return im;
}

TEST(WorkerBackends, RegistryMakesBuiltinsAndNamesTheKnownOnes) {
  const BackendRegistry registry = BuiltinBackends();
  EXPECT_EQ(registry.names(), (std::vector<std::string>{"identity", "classical"}));
  EXPECT_EQ(registry.Make("identity", {})->name(), "identity");
  try {
    registry.Make("oracle", {});
    FAIL() << "no error";
  } catch (const Error& e) {
    EXPECT_STREQ(e.what(), "unknown worker backend 'oracle'; known: identity, classical");
  }
  BackendRegistry more = BuiltinBackends();
  EXPECT_THROW(more.Add("identity", "again", [](const BackendOptions&) { return nullptr; }), Error);
}

TEST(WorkerBackends, IdentityReturnsTheInputsRgbCleaned) {
  io::Image in = ShadowScene(4);
  in.at(0, 1, 1) = std::numeric_limits<float>::quiet_NaN();
  in.at(1, 2, 2) = 1.5f;
  const io::Image out = BuiltinBackends().Make("identity", {})->Refine(in, Request{});
  ASSERT_EQ(out.bands, 3);
  EXPECT_EQ(out.at(0, 1, 1), 0.0f);
  EXPECT_EQ(out.at(1, 2, 2), 1.0f);
  EXPECT_EQ(out.at(2, 20, 20), in.at(2, 20, 20));
}

TEST(WorkerBackends, ClassicalKeepsAnImageWithoutHolesAndItsShadowLayout) {
  const io::Image in = ShadowScene(3);
  const io::Image out = ClassicalRepair(in);
  ASSERT_EQ(out.width, in.width);
  ASSERT_EQ(out.height, in.height);
  double max_diff = 0;
  for (std::size_t i = 0; i < in.data.size(); ++i)
    max_diff = std::max(max_diff, double(std::abs(out.data[i] - in.data[i])));
  EXPECT_LT(max_diff, 0.01);
  for (int r = 0; r < in.height; ++r)
    for (int c = 0; c < in.width; ++c) EXPECT_EQ(out.at(0, r, c) < 0.35f, in.at(0, r, c) < 0.35f) << c << "," << r;
}

TEST(WorkerBackends, ClassicalFillsHolesFromTheirSurroundings) {
  io::Image in = ShadowScene(4);
  for (int r = 4; r < 8; ++r) {
    for (int c = 38; c < 42; ++c) {
      in.at(3, r, c) = 0.0f;  // not covered by the render
      in.at(0, r, c) = std::numeric_limits<float>::quiet_NaN();
    }
  }
  in.at(1, 30, 5) = std::numeric_limits<float>::quiet_NaN();  // one lone NaN, alpha 1
  const io::Image out = ClassicalRepair(in);
  for (int r = 4; r < 8; ++r) {
    for (int c = 38; c < 42; ++c) {
      ASSERT_TRUE(std::isfinite(out.at(0, r, c)));
      EXPECT_NEAR(out.at(0, r, c), 0.55f + 0.002f * static_cast<float>(c), 0.03f);
    }
  }
  EXPECT_NEAR(out.at(1, 30, 5), 0.65f, 0.03f);
  // Deterministic.
  const io::Image again = ClassicalRepair(in);
  EXPECT_EQ(again.data, out.data);
}

TEST(WorkerBackends, ClassicalRefusesAnImageThatIsAllHoles) {
  io::Image in(8, 8, 4, 0.0f);
  EXPECT_THROW(ClassicalRepair(in), Error);
}

TEST(WorkerBackends, ClassicalEmbedsTheColourLayout) {
  io::Image in(8, 8, 4, 0.5f);
  for (int r = 2; r < 4; ++r)
    for (int c = 2; c < 4; ++c) in.at(0, r, c) = 0.15f;  // cell (1, 1) of the 4 x 4 grid
  in.at(0, 0, 0) = 0.9f;
  in.at(3, 0, 0) = 0.0f;  // a hole: left out of cell (0, 0)
  const std::vector<float> e = ColourLayoutDescriptor(in);
  ASSERT_EQ(e.size(), std::size_t(kClassicalEmbedGrid * kClassicalEmbedGrid * kRgbBands * 2));
  for (float v : e) EXPECT_TRUE(std::isfinite(v));
  const std::size_t cell11 = (1 * kClassicalEmbedGrid + 1) * kRgbBands * 2;
  EXPECT_NEAR(e[cell11], 0.15f, 1e-6f);     // red mean
  EXPECT_NEAR(e[cell11 + 1], 0.0f, 1e-4f);  // red spread
  EXPECT_NEAR(e[cell11 + 2], 0.5f, 1e-6f);  // green mean
  EXPECT_NEAR(e[0], 0.5f, 1e-6f);           // cell (0, 0) without its hole
}

TEST(WorkerBackends, ClassicalHasNoDepth) {
  const auto classical = BuiltinBackends().Make("classical", {});
  const std::vector<Op> caps = classical->capabilities();
  EXPECT_EQ(std::count(caps.begin(), caps.end(), Op::kDepth), 0);
  EXPECT_THROW(classical->Depth(ShadowScene(3), Request{}), Error);
}

TEST(WorkerBackends, ResizeAveragesWhenShrinking) {
  io::Image in(4, 2, 1, 0.0f);
  in.at(0, 0, 0) = in.at(0, 0, 1) = in.at(0, 1, 0) = in.at(0, 1, 1) = 1.0f;
  const io::Image out = ResizeImage(in, 2, 1);
  EXPECT_NEAR(out.at(0, 0, 0), 1.0f, 1e-6f);
  EXPECT_NEAR(out.at(0, 0, 1), 0.0f, 1e-6f);
  EXPECT_EQ(ResizeImage(in, 8, 4).width, 8);
}

}  // namespace
}  // namespace satsplat::worker
