// `satsplat eval images` end to end: the executable, its JSON and summary, and its one-line errors.
#include <gtest/gtest.h>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>

#include "cli_helpers.h"
#include "eval/lpips.h"
#include "image_files.h"
#include "io/npy.h"
#include "util/atomic_file.h"
#include "util/rng.h"

namespace satsplat::eval {
namespace {
namespace fs = std::filesystem;
using satsplat::testing::CommandResult;
using satsplat::testing::RunSatsplat;
using testing::FreshImageDir;
using testing::TextureImage;
using testing::WriteFloatTiff;
using testing::WritePngImage;

// <dir>/pred and <dir>/ref with `count` RGB PNG pairs a.png, b.png, ...: the prediction darker than the reference.
fs::path ImageFolders(const std::string& name, int count = 2, int size = 40) {
  const fs::path dir = FreshImageDir("cli_" + name);
  fs::create_directories(dir / "pred");
  fs::create_directories(dir / "ref");
  for (int i = 0; i < count; ++i) {
    const io::Image ref = TextureImage(size, size, 3, 100 + static_cast<std::uint64_t>(i));
    io::Image pred = ref;
    for (float& v : pred.data) v *= 0.9f;
    const std::string file = std::string(1, static_cast<char>('a' + i)) + ".png";
    WritePngImage(dir / "ref" / file, ref);
    WritePngImage(dir / "pred" / file, pred);
  }
  return dir;
}

std::string Args(const fs::path& dir) {
  return "eval images --pred " + (dir / "pred").string() + " --ref " + (dir / "ref").string();
}

// Exit status 1, one line on stderr naming `file`, and no report.
void ExpectOneLineError(const CommandResult& r, const std::string& file, const fs::path& json) {
  EXPECT_EQ(r.status, 1) << r.err;
  EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;
  EXPECT_NE(r.err.find(file), std::string::npos) << r.err;
  EXPECT_FALSE(fs::exists(json));
  for (const auto& e : fs::directory_iterator(json.parent_path())) {
    EXPECT_EQ(e.path().filename().string().find(".tmp"), std::string::npos) << e.path();
  }
}

TEST(EvalImagesCli, JsonAndSummary) {
  const fs::path dir = ImageFolders("json");
  const fs::path json = dir / "R.json";
  const CommandResult r = RunSatsplat(Args(dir) + " --json " + json.string());
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_EQ(std::count(r.out.begin(), r.out.end(), '\n'), 1) << r.out;
  EXPECT_NE(r.out.find("2 images"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("CW-SSIM"), std::string::npos) << r.out;
  const auto j = nlohmann::json::parse(ReadTextFile(json));
  ASSERT_EQ(j["images"].size(), 2u);
  EXPECT_EQ(j["images"][0]["name"], "a.png");
  for (const char* key : {"psnr_db", "psnr_hist_db", "ssim", "cw_ssim"}) {
    EXPECT_TRUE(j["images"][1][key].is_number()) << key;
    EXPECT_NEAR(j["mean"][key].get<double>(),
                (j["images"][0][key].get<double>() + j["images"][1][key].get<double>()) / 2, 1e-9)
        << key;
  }
  EXPECT_GT(j["mean"]["psnr_hist_db"].get<double>(), j["mean"]["psnr_db"].get<double>());
  for (const char* key : {"lpips", "fid_clip", "cmmd"}) {
    EXPECT_FALSE(j.contains(key)) << key;
    EXPECT_FALSE(j["mean"].contains(key)) << key;
  }
}

// --lpips: LPIPS per image and its mean with a weights folder (random weights here); a folder that is not one is
// a one-line error naming it before anything is scored.
TEST(EvalImagesCli, LpipsWithAWeightsFolder) {
  const fs::path dir = ImageFolders("lpips", 2, 48);
  LpipsNet net;
  Rng rng(4);
  for (int k = 0; k < kLpipsLayers; ++k) {
    const ConvShape& s = kAlexNetConvs[k];
    net.conv[k] = ConvLayer{s.out,
                            s.in,
                            s.kernel,
                            s.stride,
                            s.pad,
                            Eigen::MatrixXf(s.out, s.in * s.kernel * s.kernel),
                            Eigen::VectorXf(s.out)};
    for (Eigen::Index i = 0; i < net.conv[k].weight.size(); ++i) {
      net.conv[k].weight.data()[i] = static_cast<float>(rng.Normal(0, 0.05));
    }
    for (int c = 0; c < s.out; ++c) net.conv[k].bias(c) = static_cast<float>(rng.Normal(0, 0.1));
    net.lin[k] = Eigen::VectorXf::Constant(s.out, 0.5f);
  }
  SaveLpipsNet(dir / "weights", net);
  const fs::path json = dir / "R.json";
  const CommandResult r =
      RunSatsplat(Args(dir) + " --lpips " + (dir / "weights").string() + " --json " + json.string());
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_NE(r.out.find("LPIPS"), std::string::npos) << r.out;
  const auto j = nlohmann::json::parse(ReadTextFile(json));
  const double a = j["images"][0]["lpips"].get<double>(), b = j["images"][1]["lpips"].get<double>();
  EXPECT_GT(a, 0.0);
  EXPECT_GT(b, 0.0);
  EXPECT_NEAR(j["mean"]["lpips"].get<double>(), (a + b) / 2, 1e-12);

  fs::remove(dir / "weights" / "conv5_weight.npy");
  const fs::path json2 = dir / "R2.json";
  ExpectOneLineError(
      RunSatsplat(Args(dir) + " --lpips " + (dir / "weights").string() + " --json " + json2.string()),
      "conv5_weight.npy", json2);
}

// --embed-worker: FID-CLIP and CMMD from a worker's embeddings of every scored image (the in-tree classical
// worker's colour statistics here): 0 for a folder against itself, positive against other images; a worker
// without 'embed', or the worker beside feature files, is a one-line error before anything is written.
TEST(EvalImagesCli, EmbeddingsFromAWorker) {
  const fs::path dir = ImageFolders("embed", 3);
  const std::string worker =
      std::string(" --embed-worker \"") + SATSPLAT_EXE + " --log-level warn worker --backend ";
  const fs::path json = dir / "R.json";
  const CommandResult r = RunSatsplat(Args(dir) + worker + "classical\" --json " + json.string());
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_NE(r.out.find("FID-CLIP"), std::string::npos) << r.out;
  const auto j = nlohmann::json::parse(ReadTextFile(json));
  EXPECT_EQ(j["features"]["pred"], 3);
  EXPECT_EQ(j["features"]["ref"], 3);
  EXPECT_GT(j["fid_clip"].get<double>(), 0.0);
  EXPECT_GT(j["cmmd"].get<double>(), 0.0);
  EXPECT_EQ(j["mean"]["fid_clip"], j["fid_clip"]);
  EXPECT_EQ(j["mean"]["cmmd"], j["cmmd"]);

  const fs::path self = dir / "self.json";
  const CommandResult same = RunSatsplat("eval images --pred " + (dir / "ref").string() + " --ref " +
                                         (dir / "ref").string() + worker + "classical\" --json " + self.string());
  ASSERT_EQ(same.status, 0) << same.err;
  const auto k = nlohmann::json::parse(ReadTextFile(self));
  EXPECT_NEAR(k["fid_clip"].get<double>(), 0.0, 1e-9);
  EXPECT_NEAR(k["cmmd"].get<double>(), 0.0, 1e-12);

  const fs::path bad = dir / "bad.json";
  const CommandResult no_embed = RunSatsplat(Args(dir) + worker + "identity\" --json " + bad.string());
  EXPECT_EQ(no_embed.status, 1) << no_embed.err;
  EXPECT_NE(no_embed.err.find("cannot 'embed'"), std::string::npos) << no_embed.err;
  EXPECT_FALSE(fs::exists(bad));
  io::WriteNpyMatrix(dir / "p.npy", io::NpyMatrix{2, 1, {0, 1}});
  const CommandResult both =
      RunSatsplat(Args(dir) + worker + "classical\" --pred-features " + (dir / "p.npy").string() +
                  " --ref-features " + (dir / "p.npy").string() + " --json " + bad.string());
  EXPECT_EQ(both.status, 1) << both.err;
  EXPECT_NE(both.err.find("--embed-worker"), std::string::npos) << both.err;
  EXPECT_FALSE(fs::exists(bad));
}

TEST(EvalImagesCli, MasksNodataAndFeatures) {
  const fs::path dir = FreshImageDir("cli_mask");
  for (const char* sub : {"pred", "ref", "mask"}) fs::create_directories(dir / sub);
  io::Image ref = TextureImage(40, 40, 1, 7);
  io::Image pred = ref;
  for (int r = 0; r < 40; ++r) pred.at(0, r, 0) = -1.f;  // nodata column
  WriteFloatTiff(dir / "pred" / "v.tif", pred, -1.0);
  WriteFloatTiff(dir / "ref" / "v.tif", ref);
  io::Image mask(40, 40, 1, 1.f);
  for (int c = 0; c < 40; ++c) mask.at(0, 39, c) = 0.f;  // last row masked out
  io::GeoTiffOptions o;
  o.type = io::SampleType::kByte;
  io::WriteGeoTiff(dir / "mask" / "v.tif", mask, o);
  io::NpyMatrix x, y;
  x.rows = y.rows = 3;
  x.cols = y.cols = 2;
  x.data = {0, 0, 1, 0, 0, 1};
  y.data = {0.5, 0, 1, 1, 0, 2};
  io::WriteNpyMatrix(dir / "p.npy", x);
  io::WriteNpyMatrix(dir / "r.npy", y, /*float32=*/true);
  const fs::path json = dir / "R.json";
  const CommandResult r = RunSatsplat(Args(dir) + " --mask " + (dir / "mask").string() + " --pred-features " +
                                      (dir / "p.npy").string() + " --ref-features " + (dir / "r.npy").string() +
                                      " --json " + json.string());
  ASSERT_EQ(r.status, 0) << r.err;
  const auto j = nlohmann::json::parse(ReadTextFile(json));
  EXPECT_EQ(j["images"][0]["valid_pixels"], 39 * 39);
  EXPECT_TRUE(j["images"][0]["psnr_db"].is_null());  // identical on the valid pixels
  EXPECT_TRUE(j["fid_clip"].is_number());
  EXPECT_GT(j["cmmd"].get<double>(), 0.0);
  EXPECT_NE(r.out.find("FID-CLIP"), std::string::npos) << r.out;
  const CommandResult u = RunSatsplat(Args(dir) + " --pred-features " + (dir / "p.npy").string() +
                                      " --ref-features " + (dir / "r.npy").string() + " --unbiased-mmd");
  ASSERT_EQ(u.status, 0) << u.err;
}

TEST(EvalImagesCli, BadInputsAreOneLineErrorsNamingTheFile) {
  const fs::path dir = ImageFolders("bad");
  const fs::path json = dir / "R.json";
  const std::string out = " --json " + json.string();
  // A prediction without its reference.
  WritePngImage(dir / "pred" / "lonely.png", TextureImage(40, 40, 3, 1));
  ExpectOneLineError(RunSatsplat(Args(dir) + out), (dir / "ref" / "lonely.png").string(), json);
  fs::remove(dir / "pred" / "lonely.png");
  // Size mismatch.
  WritePngImage(dir / "pred" / "c.png", TextureImage(40, 40, 3, 2));
  WritePngImage(dir / "ref" / "c.png", TextureImage(41, 40, 3, 2));
  ExpectOneLineError(RunSatsplat(Args(dir) + out), (dir / "pred" / "c.png").string(), json);
  // An unreadable image.
  std::ofstream(dir / "ref" / "c.png", std::ios::trunc) << "not a png";
  ExpectOneLineError(RunSatsplat(Args(dir) + out), (dir / "ref" / "c.png").string(), json);
  fs::remove(dir / "pred" / "c.png");
  // Feature dimensions that differ, one feature file alone, a feature file that is not .npy.
  io::NpyMatrix x, y;
  x.rows = y.rows = 3;
  x.cols = 2;
  y.cols = 3;
  x.data.assign(6, 0.5);
  y.data.assign(9, 0.25);
  io::WriteNpyMatrix(dir / "p.npy", x);
  io::WriteNpyMatrix(dir / "r.npy", y);
  const std::string feats =
      " --pred-features " + (dir / "p.npy").string() + " --ref-features " + (dir / "r.npy").string();
  ExpectOneLineError(RunSatsplat(Args(dir) + feats + out), (dir / "p.npy").string(), json);
  ExpectOneLineError(RunSatsplat(Args(dir) + " --pred-features " + (dir / "p.npy").string() + out),
                     "--ref-features", json);
  std::ofstream(dir / "r.npy", std::ios::trunc) << "text";
  ExpectOneLineError(RunSatsplat(Args(dir) + feats + out), (dir / "r.npy").string(), json);
  // An empty prediction folder, a missing one.
  const fs::path empty = dir / "empty";
  fs::create_directories(empty);
  ExpectOneLineError(
      RunSatsplat("eval images --pred " + empty.string() + " --ref " + (dir / "ref").string() + out),
      empty.string(), json);
  ExpectOneLineError(
      RunSatsplat("eval images --pred " + (dir / "nope").string() + " --ref " + (dir / "ref").string() + out),
      (dir / "nope").string(), json);
  // A mask folder without the image's mask.
  fs::create_directories(dir / "masks");
  ExpectOneLineError(RunSatsplat(Args(dir) + " --mask " + (dir / "masks").string() + out),
                     (dir / "masks" / "a.png").string(), json);
  // A required option missing is a usage error.
  EXPECT_NE(RunSatsplat("eval images --pred " + (dir / "pred").string()).status, 0);
}

}  // namespace
}  // namespace satsplat::eval
