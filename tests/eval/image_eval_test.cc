#include "eval/image_eval.h"

#include <gtest/gtest.h>

#include <cmath>
#include <fstream>

#include "image_files.h"
#include "io/npy.h"
#include "test_main.h"
#include "util/error.h"

namespace satsplat::eval {
namespace {
namespace fs = std::filesystem;
using testing::FreshImageDir;
using testing::TextureImage;
using testing::WriteFloatTiff;
using testing::WritePngImage;

TEST(ImageEval, PngsAreScaledToUnitRangeByTheirBitDepth) {
  const fs::path dir = FreshImageDir("scaling");
  io::Image img(3, 2, 3);
  img.data = {0.f, 1.f, 0.5f, 0.2f, 0.4f, 0.6f, 1.f, 1.f, 1.f, 0.f, 0.f, 0.f, 0.1f, 0.3f, 0.9f, 0.7f, 0.8f, 0.25f};
  WritePngImage(dir / "a8.png", img);
  WritePngImage(dir / "a16.png", img, /*sixteen_bit=*/true);
  const LoadedImage a8 = LoadScoredImage(dir / "a8.png");
  const LoadedImage a16 = LoadScoredImage(dir / "a16.png");
  ASSERT_EQ(a8.image.bands, 3);
  ASSERT_EQ(a16.image.bands, 3);
  for (std::size_t i = 0; i < img.data.size(); ++i) {
    EXPECT_FLOAT_EQ(a8.image.data[i], static_cast<float>(std::round(img.data[i] * 255.0) / 255.0));
    EXPECT_FLOAT_EQ(a16.image.data[i], static_cast<float>(std::round(img.data[i] * 65535.0) / 65535.0));
  }
  EXPECT_EQ(a8.valid, PixelMask(6, 1));
}

TEST(ImageEval, AlphaNodataAndNanAreInvalid) {
  const fs::path dir = FreshImageDir("validity");
  io::Image rgba(2, 2, 4, 0.5f);
  rgba.at(3, 0, 1) = 0.f;  // transparent
  WritePngImage(dir / "rgba.png", rgba);
  const LoadedImage a = LoadScoredImage(dir / "rgba.png");
  EXPECT_EQ(a.image.bands, 3);
  EXPECT_EQ(a.valid, (PixelMask{1, 0, 1, 1}));
  io::Image f(2, 2, 2, 0.25f);
  f.at(1, 1, 0) = -9999.f;
  f.at(0, 0, 0) = std::numeric_limits<float>::quiet_NaN();
  WriteFloatTiff(dir / "f.tif", f, -9999.0);
  const LoadedImage t = LoadScoredImage(dir / "f.tif");
  EXPECT_EQ(t.valid, (PixelMask{0, 1, 0, 1}));
  EXPECT_FLOAT_EQ(t.image.at(0, 0, 1), 0.25f);  // floats as they are
  io::Image i16(2, 2, 1, 3.f);
  io::GeoTiffOptions o;
  o.type = io::SampleType::kInt16;
  io::WriteGeoTiff(dir / "i16.tif", i16, o);
  EXPECT_THROW(LoadScoredImage(dir / "i16.tif"), FileError);
}

TEST(ImageEval, FoldersArePairedByNameAndAveraged) {
  const fs::path dir = FreshImageDir("folders");
  fs::create_directories(dir / "pred");
  fs::create_directories(dir / "ref");
  const std::uint64_t seed = satsplat::testing::TestSeed();
  for (int i = 0; i < 3; ++i) {
    const io::Image ref = TextureImage(48, 40, 3, seed + static_cast<std::uint64_t>(i));
    io::Image pred = ref;
    for (float& v : pred.data) v = std::clamp(v + 0.02f * static_cast<float>(i + 1), 0.f, 1.f);
    const std::string name = "view" + std::to_string(2 - i) + ".png";
    WritePngImage(dir / "ref" / name, ref);
    WritePngImage(dir / "pred" / name, pred);
  }
  std::ofstream(dir / "pred" / "notes.txt") << "ignored";
  std::ofstream(dir / "ref" / "extra.png") << "a reference without prediction is ignored";
  ImageEvalInputs in;
  in.pred_dir = dir / "pred";
  in.ref_dir = dir / "ref";
  const ImageEvalReport r = EvaluateImageFolders(in);
  ASSERT_EQ(r.images.size(), 3u);
  EXPECT_EQ(r.images[0].name, "view0.png");
  EXPECT_EQ(r.images[2].name, "view2.png");
  double psnr = 0, ssim = 0;
  for (const NamedImageScores& s : r.images) {
    psnr += s.scores.psnr_db / 3;
    ssim += s.scores.ssim / 3;
    EXPECT_GT(s.scores.psnr_hist_db, s.scores.psnr_db);
    EXPECT_EQ(s.scores.valid_pixels, 48 * 40);
  }
  EXPECT_NEAR(r.mean.psnr_db, psnr, 1e-9);
  EXPECT_NEAR(r.mean.ssim, ssim, 1e-12);
  // view2 has the smallest offset: the best PSNR. The same scores as the library's on the files' values.
  EXPECT_GT(r.images[2].scores.psnr_db, r.images[0].scores.psnr_db);
  const LoadedImage p = LoadScoredImage(dir / "pred" / "view1.png"),
                    q = LoadScoredImage(dir / "ref" / "view1.png");
  EXPECT_DOUBLE_EQ(r.images[1].scores.cw_ssim, CwSsim(p.image, q.image, {}));
  const nlohmann::json j = ToJson(r);
  EXPECT_FALSE(j.contains("fid_clip"));
  EXPECT_FALSE(j.contains("cmmd"));
  EXPECT_FALSE(j["mean"].contains("lpips"));
  EXPECT_FALSE(j["mean"].contains("cw_ssim_levels"));
  EXPECT_NE(ToSummary(r).find("3 images"), std::string::npos);
  // With the per-level diagnostic: each image's levels as the library's, their means in "mean".
  in.cw_ssim_levels = true;
  const ImageEvalReport rl = EvaluateImageFolders(in);
  const std::vector<CwSsimLevelScore> levels = CwSsimLevels(p.image, q.image, {});
  ASSERT_EQ(rl.images[1].cw_ssim_levels.size(), levels.size());
  EXPECT_DOUBLE_EQ(rl.images[1].cw_ssim_levels[0].energy_ratio, levels[0].energy_ratio);
  const nlohmann::json jl = ToJson(rl);
  ASSERT_EQ(jl["mean"]["cw_ssim_levels"].size(), levels.size());
  double mean_ratio = 0;
  for (const NamedImageScores& s : rl.images) mean_ratio += s.cw_ssim_levels[0].energy_ratio / 3;
  EXPECT_NEAR(jl["mean"]["cw_ssim_levels"][0]["energy_ratio"].get<double>(), mean_ratio, 1e-12);
  EXPECT_EQ(jl["images"][0]["cw_ssim_levels"][2]["level"].get<int>(), 2);
}

TEST(ImageEval, FeatureFilesGiveFidAndCmmd) {
  const fs::path dir = FreshImageDir("features");
  fs::create_directories(dir / "pred");
  fs::create_directories(dir / "ref");
  const io::Image img = TextureImage(32, 32, 1, satsplat::testing::TestSeed());
  WriteFloatTiff(dir / "pred" / "a.tif", img);
  WriteFloatTiff(dir / "ref" / "a.tif", img);
  io::NpyMatrix x, y;
  x.rows = 4;
  y.rows = 3;
  x.cols = y.cols = 2;
  x.data = {0, 0, 1, 0, 0, 1, 1, 1};
  y.data = {2, 0, 0, 2, 2, 2};
  io::WriteNpyMatrix(dir / "p.npy", x, /*float32=*/true);
  io::WriteNpyMatrix(dir / "r.npy", y);
  ImageEvalInputs in;
  in.pred_dir = dir / "pred";
  in.ref_dir = dir / "ref";
  in.pred_features = dir / "p.npy";
  in.ref_features = dir / "r.npy";
  const ImageEvalReport r = EvaluateImageFolders(in);
  Eigen::MatrixXd ex(4, 2), ey(3, 2);
  ex << 0, 0, 1, 0, 0, 1, 1, 1;
  ey << 2, 0, 0, 2, 2, 2;
  ASSERT_TRUE(r.fid_clip && r.cmmd);
  EXPECT_NEAR(*r.fid_clip, FrechetDistance(ex, ey), 1e-12);
  EXPECT_NEAR(*r.cmmd, Mmd(ex, ey), 1e-12);
  // Identical images: PSNR is +inf, written as null.
  EXPECT_TRUE(std::isinf(r.images[0].scores.psnr_db));
  const nlohmann::json j = ToJson(r);
  EXPECT_TRUE(j["images"][0]["psnr_db"].is_null());
  EXPECT_NEAR(j["images"][0]["ssim"].get<double>(), 1.0, 1e-12);
  EXPECT_TRUE(j.contains("fid_clip"));
  EXPECT_EQ(j["features"]["pred"], 4);
}

}  // namespace
}  // namespace satsplat::eval
