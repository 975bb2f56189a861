// The model's DSM: holes (alpha <= 0.5) filled from the measured cells by default and flagged in the mask layer,
// or left as nodata with export.fill_holes = false.
#include "jobs/model_dsm.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <string>

#include "io/raster.h"
#include "test_main.h"

namespace satsplat::jobs {
namespace {
namespace fs = std::filesystem;

// A 20 m x 20 m tile whose west half carries a flat roof of surfels at 7 m: the east half is a hole.
struct HalfCoveredTile {
  JobContext ctx;
  optim::SceneModel model;
  explicit HalfCoveredTile(const std::string& name) {
    ctx.options.out = fs::temp_directory_path() / (name + "_" + std::to_string(::getpid()));
    fs::remove_all(ctx.options.out);
    fs::create_directories(ctx.options.out);
    ctx.frame.emplace(geo::UtmZone{32, true}, Eigen::Vector3d(500000, 5000000, 100));
    ctx.x0 = -10, ctx.y0 = -10, ctx.x1 = 10, ctx.y1 = 10;
    constexpr int kCols = 40, kRows = 80;  // 0.25 m apart over x in [-10, 0), y in [-10, 10)
    model.surfels = splat::Surfels<float>(kCols * kRows, 3);
    for (int k = 0; k < kCols * kRows; ++k) {
      const int i = k % kCols, j = k / kCols;
      model.surfels.means_in_tile.row(k) << float(-10 + 0.25 * (i + 0.5)), float(-10 + 0.25 * (j + 0.5)), 7.0f;
      model.surfels.quats.row(k) << 1, 0, 0, 0;
      model.surfels.log_scales.row(k).setConstant(float(std::log(0.25)));
      model.surfels.opacity_logits(k) = 5.0f;
      model.surfels.features.row(k).setConstant(0.5f);
    }
  }
};

TEST(ModelDsm, FillsHolesByDefaultAndFlagsThemInTheMask) {
  HalfCoveredTile t("satsplat_model_dsm_fill");
  ASSERT_TRUE(t.ctx.options.config.exports.fill_holes);
  const fs::path path = t.ctx.Out("dsm.tif");
  const ModelDsmStats stats = WriteModelDsm(t.ctx, t.model, path);
  EXPECT_EQ(ModelDsmMaskPath(path), t.ctx.Out("dsm_mask.tif"));
  EXPECT_EQ(stats.cells, 40 * 40);
  EXPECT_GT(stats.measured_fraction(), 0.4);
  EXPECT_LT(stats.measured_fraction(), 0.6);
  EXPECT_EQ(stats.filled, stats.cells - stats.measured);
  const io::Image dsm = io::RasterFile(path).Read();
  const io::Image mask = io::RasterFile(ModelDsmMaskPath(path)).Read();
  ASSERT_EQ(mask.width, dsm.width);
  std::int64_t flagged = 0;
  for (int r = 0; r < dsm.height; ++r)
    for (int c = 0; c < dsm.width; ++c) {
      EXPECT_NEAR(dsm.at(0, r, c), 107.0f, 1e-3) << r << " " << c;  // the roof's 7 m over the origin's 100 m
      const float m = mask.at(0, r, c);
      EXPECT_TRUE(m == float(kDsmMaskMeasured) || m == float(kDsmMaskFilled));
      flagged += m == float(kDsmMaskFilled);
      if (c < 15) {
        EXPECT_EQ(m, float(kDsmMaskMeasured)) << r << " " << c;  // under the roof
      }
      if (c >= 25) {
        EXPECT_EQ(m, float(kDsmMaskFilled)) << r << " " << c;  // the hole
      }
    }
  EXPECT_EQ(flagged, stats.filled);
  fs::remove_all(t.ctx.options.out);
}

TEST(ModelDsm, LeavesHolesAsNodataWhenAsked) {
  HalfCoveredTile t("satsplat_model_dsm_nofill");
  t.ctx.options.config.exports.fill_holes = false;
  const fs::path path = t.ctx.Out("dsm.tif");
  const ModelDsmStats stats = WriteModelDsm(t.ctx, t.model, path);
  EXPECT_EQ(stats.filled, 0);
  const io::Image dsm = io::RasterFile(path).Read();
  const io::Image mask = io::RasterFile(ModelDsmMaskPath(path)).Read();
  std::int64_t empty = 0;
  for (int r = 0; r < dsm.height; ++r)
    for (int c = 0; c < dsm.width; ++c) {
      const bool hole = dsm.at(0, r, c) == kDsmNodata;
      EXPECT_EQ(mask.at(0, r, c), float(hole ? kDsmMaskEmpty : kDsmMaskMeasured));
      empty += hole;
    }
  EXPECT_EQ(empty, stats.cells - stats.measured);
  EXPECT_GT(empty, 0);
  fs::remove_all(t.ctx.options.out);
}

}  // namespace
}  // namespace satsplat::jobs
