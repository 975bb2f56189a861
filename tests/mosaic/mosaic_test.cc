#include "mosaic/mosaic.h"

#include <gdal.h>
#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <cstring>
#include <map>
#include <random>

#include "io/model_store.h"
#include "io/raster.h"
#include "test_main.h"
#include "test_util.h"

namespace satsplat::mosaic {
namespace {
namespace fs = std::filesystem;

constexpr int kEpsg = 32617;
constexpr double kGsd = 0.5;
constexpr double kE0 = 436000.0, kN1 = 3358000.0;

fs::path Scratch(const std::string& name) {
  return testing::FreshDir("mosaic", name + "_" + std::to_string(::getpid()));
}

// A layout of rows x cols tiles over a width x height grid: cores split as evenly as whole cells allow (as
// `satsplat plan` does), extents grown by `halo` cells.
struct Layout {
  MosaicGrid grid;
  struct Cell {
    int c0, r0, c1, r1;  // extent on the grid, [c0, c1) x [r0, r1)
    double centre_e, centre_n;
  };
  std::vector<Cell> cells;
};
Layout MakeLayout(int width, int height, int rows, int cols, int halo) {
  Layout l;
  l.grid = {kEpsg, kE0, kN1, kGsd, width, height};
  auto start = [](int n, int parts, int k) { return k * (n / parts) + std::min(k, n % parts); };
  for (int r = 0; r < rows; ++r)
    for (int c = 0; c < cols; ++c) {
      const int x0 = start(width, cols, c), x1 = start(width, cols, c + 1);
      const int y0 = start(height, rows, r), y1 = start(height, rows, r + 1);
      l.cells.push_back({std::max(0, x0 - halo), std::max(0, y0 - halo), std::min(width, x1 + halo),
                         std::min(height, y1 + halo), kE0 + 0.5 * (x0 + x1) * kGsd, kN1 - 0.5 * (y0 + y1) * kGsd});
    }
  return l;
}

io::GeoTiffOptions DsmOptions(double e0, double n1) {
  io::GeoTiffOptions o;
  o.nodata = kDsmNodata;
  o.georeference = io::GeoReference{{e0, kGsd, 0, n1, 0, -kGsd}, kEpsg, ""};
  return o;
}

// Cuts each tile's window out of `source` (plus a per-tile offset) and writes it as the tile's DSM.
std::vector<MosaicTile> CutTiles(const Layout& l, const io::Image& source, const fs::path& dir,
                                 const std::vector<float>& offsets = {}) {
  std::vector<MosaicTile> tiles;
  for (std::size_t k = 0; k < l.cells.size(); ++k) {
    const auto& c = l.cells[k];
    io::Image t(c.c1 - c.c0, c.r1 - c.r0, 1);
    for (int r = 0; r < t.height; ++r)
      for (int q = 0; q < t.width; ++q) {
        const float v = source.at(0, c.r0 + r, c.c0 + q);
        t.at(0, r, q) = v == kDsmNodata || offsets.empty() ? v : v + offsets[k];
      }
    const fs::path p = dir / ("tile" + std::to_string(k) + ".tif");
    io::WriteGeoTiff(p, t, DsmOptions(kE0 + c.c0 * kGsd, kN1 - c.r0 * kGsd));
    tiles.push_back({"t" + std::to_string(k), c.centre_e, c.centre_n, p, {}});
  }
  return tiles;
}

TEST(MosaicDsm, TilesCutFromOneDsmReproduceItBitForBit) {
  const fs::path dir = Scratch("exact");
  // Large enough for the COG to carry overviews (more than one 512-cell block a side).
  const Layout l = MakeLayout(1100, 700, 2, 3, 16);
  std::mt19937 rng(satsplat::testing::TestSeed());
  std::uniform_real_distribution<float> h(-30.0f, 60.0f);
  io::Image source(1100, 700, 1);
  for (float& v : source.data) v = h(rng);
  for (int r = 300; r < 340; ++r)
    for (int c = 350; c < 420; ++c) source.at(0, r, c) = kDsmNodata;  // a hole across a bisector
  const auto tiles = CutTiles(l, source, dir);
  const auto stats = MosaicDsm(tiles, l.grid, {}, dir / "mosaic.tif");
  EXPECT_EQ(stats.tiles, 6);
  EXPECT_EQ(stats.valid_cells, 1100 * 700 - 40 * 70);
  io::RasterFile out(dir / "mosaic.tif");
  ASSERT_EQ(out.width(), 1100);
  ASSERT_EQ(out.height(), 700);
  const io::Image m = out.Read();
  ASSERT_EQ(std::memcmp(m.data.data(), source.data.data(), source.data.size() * sizeof(float)), 0);
  ASSERT_TRUE(out.nodata().has_value());
  EXPECT_EQ(*out.nodata(), double(kDsmNodata));
  EXPECT_EQ(out.georeference()->epsg, kEpsg);
  // A Cloud-Optimized GeoTIFF with overviews.
  EXPECT_EQ(out.Metadata("IMAGE_STRUCTURE")["LAYOUT"], "COG");
  GDALDatasetH ds = GDALOpen((dir / "mosaic.tif").c_str(), GA_ReadOnly);
  ASSERT_NE(ds, nullptr);
  EXPECT_GE(GDALGetOverviewCount(GDALGetRasterBand(ds, 1)), 1);
  GDALClose(ds);
}

TEST(MosaicDsm, EachPixelComesFromTheNearestTileCentre) {
  const fs::path dir = Scratch("nearest");
  const Layout l = MakeLayout(120, 90, 2, 3, 10);
  io::Image zero(120, 90, 1, 0.0f);
  const std::vector<float> ids = {0, 1, 2, 3, 4, 5};
  const auto tiles = CutTiles(l, zero, dir, ids);
  MosaicDsm(tiles, l.grid, {}, dir / "m.tif");
  const io::Image m = io::RasterFile(dir / "m.tif").Read();
  const BisectorPartition part(tiles);
  for (int r = 0; r < 90; ++r)
    for (int c = 0; c < 120; ++c) {
      const double e = kE0 + (c + 0.5) * kGsd, n = kN1 - (r + 0.5) * kGsd;
      ASSERT_EQ(m.at(0, r, c), float(part.Nearest(e, n))) << r << "," << c;
    }
}

// The bucketed nearest-centre search against a plain scan over every centre, with ties to the lowest index.
TEST(BisectorPartition, NearestMatchesTheBruteForceScan) {
  std::mt19937 rng(satsplat::testing::TestSeed());
  for (int layout = 0; layout < 3; ++layout) {
    std::vector<MosaicTile> tiles;
    std::uniform_real_distribution<double> u(0, 1000);
    if (layout == 0) {  // a plan's regular grid, with duplicate-distance ties on the bisectors
      for (int r = 0; r < 7; ++r)
        for (int c = 0; c < 9; ++c) tiles.push_back({"", 100.0 * c, -100.0 * r, {}, {}});
    } else {  // scattered centres, some very close
      for (int i = 0; i < 60; ++i) tiles.push_back({"", u(rng), u(rng), {}, {}});
      tiles.push_back({"", tiles[3].centre_e + 1e-3, tiles[3].centre_n, {}, {}});
    }
    const BisectorPartition part(tiles);
    std::uniform_real_distribution<double> q(-600, 1600);
    for (int k = 0; k < 4000; ++k) {
      double e = q(rng), n = q(rng);
      if (layout == 0 && k % 4 == 0) e = 50.0 * std::round(e / 50.0), n = -50.0 * std::round(n / 50.0);
      int best = -1;
      double best_d2 = 1e300;
      for (int i = 0; i < int(tiles.size()); ++i) {
        const double d2 = part.Distance2(i, e, n);
        if (d2 < best_d2) best = i, best_d2 = d2;
      }
      ASSERT_EQ(part.Nearest(e, n), best) << layout << ": " << e << ", " << n;
    }
  }
}

TEST(MosaicDsm, ANeighbourFillsWhereTheNearestTileHasNoData) {
  const fs::path dir = Scratch("fill");
  const Layout l = MakeLayout(80, 40, 1, 2, 10);
  io::Image src(80, 40, 1, 5.0f);
  auto tiles = CutTiles(l, src, dir);
  // Blank the western tile's DSM near the bisector: the eastern tile's overlap has data there.
  io::Image west = io::RasterFile(tiles[0].dsm).Read();
  for (int r = 0; r < west.height; ++r)
    for (int c = 36; c < west.width; ++c) west.at(0, r, c) = kDsmNodata;
  io::WriteGeoTiff(tiles[0].dsm, west, DsmOptions(kE0, kN1));
  const auto stats = MosaicDsm(tiles, l.grid, {}, dir / "m.tif");
  EXPECT_EQ(stats.valid_cells, 80 * 40);
  const io::Image m = io::RasterFile(dir / "m.tif").Read();
  EXPECT_EQ(m.at(0, 20, 38), 5.0f);
}

TEST(MosaicDsm, TheBlendBandLeavesNoSeamStepAboveItsBound) {
  const fs::path dir = Scratch("blend");
  const Layout l = MakeLayout(160, 120, 2, 2, 16);
  io::Image flat(160, 120, 1, 10.0f);
  // Tiles disagree by up to 1 m: the seam a plain bisector mosaic shows.
  const std::vector<float> offsets = {0.0f, 1.0f, 0.5f, -0.25f};
  const auto tiles = CutTiles(l, flat, dir, offsets);
  auto max_step = [](const io::Image& m) {
    double s = 0;
    for (int r = 0; r < m.height; ++r)
      for (int c = 0; c < m.width; ++c) {
        if (c + 1 < m.width) s = std::max(s, double(std::abs(m.at(0, r, c + 1) - m.at(0, r, c))));
        if (r + 1 < m.height) s = std::max(s, double(std::abs(m.at(0, r + 1, c) - m.at(0, r, c))));
      }
    return s;
  };
  MosaicDsm(tiles, l.grid, {}, dir / "plain.tif");
  const io::Image plain = io::RasterFile(dir / "plain.tif").Read();
  EXPECT_NEAR(max_step(plain), 1.25, 1e-6);
  DsmMosaicOptions o;
  o.blend_band_m = 6.0;
  MosaicDsm(tiles, l.grid, o, dir / "blend.tif");
  const io::Image blend = io::RasterFile(dir / "blend.tif").Read();
  // The weights ramp the value across the band with slope at most 2 |dh| / band per metre (mosaic.h): the
  // largest step between neighbouring cells is 2 * 1.25 m * 0.5 m / 6 m = 0.208 m.
  const double bound = 2.0 * 1.25 * kGsd / o.blend_band_m;
  EXPECT_LE(max_step(blend), bound + 1e-5);
  EXPECT_LT(max_step(blend), 0.5 * max_step(plain));
  // Far from the bisectors each tile keeps its own value.
  EXPECT_FLOAT_EQ(blend.at(0, 5, 5), 10.0f);
  EXPECT_FLOAT_EQ(blend.at(0, 5, 154), 11.0f);
}

TEST(MosaicDsm, ATileOffTheGridIsRefusedNamingIt) {
  const fs::path dir = Scratch("offgrid");
  const Layout l = MakeLayout(40, 40, 1, 1, 0);
  io::WriteGeoTiff(dir / "shifted.tif", io::Image(40, 40, 1, 1.0f), DsmOptions(kE0 + 0.2, kN1));
  std::vector<MosaicTile> tiles{{"a", l.cells[0].centre_e, l.cells[0].centre_n, dir / "shifted.tif", {}}};
  const std::string e = testing::FileErrorOf([&] { MosaicDsm(tiles, l.grid, {}, dir / "m.tif"); });
  EXPECT_NE(e.find("shifted.tif: is not on the mosaic's grid"), std::string::npos) << e;
  EXPECT_FALSE(fs::exists(dir / "m.tif"));
  for (const auto& f : fs::directory_iterator(dir)) EXPECT_EQ(f.path().filename().string().rfind(".tmp", 0), std::string::npos);
  io::GeoTiffOptions other = DsmOptions(kE0, kN1);
  other.georeference->epsg = 32618;
  io::WriteGeoTiff(dir / "zone.tif", io::Image(40, 40, 1, 1.0f), other);
  tiles[0].dsm = dir / "zone.tif";
  EXPECT_NE(testing::FileErrorOf([&] { MosaicDsm(tiles, l.grid, {}, dir / "m.tif"); }).find("EPSG:32618"),
            std::string::npos);
}

TEST(GeoTiffBlockWriter, AnAbandonedWriterLeavesNothing) {
  const fs::path dir = Scratch("abandon");
  {
    io::GeoTiffBlockWriter w(dir / "x.tif", 64, 64, 1, DsmOptions(kE0, kN1));
    w.WriteWindow(0, 0, io::Image(32, 32, 1, 2.0f));
    EXPECT_THROW(w.WriteWindow(40, 40, io::Image(32, 32, 1)), Error);  // outside the raster
  }
  EXPECT_TRUE(fs::is_empty(dir));
}

// Gaussians spread over a 2 x 3 layout, each tile holding those inside its extent (so overlaps hold copies),
// in its own frame; feature channel 2 carries a Gaussian's id.
TEST(MergeGaussians, KeepsEveryGaussianExactlyOnce) {
  const fs::path dir = Scratch("merge");
  const Layout l = MakeLayout(240, 160, 2, 3, 12);
  std::mt19937 rng(satsplat::testing::TestSeed());
  std::uniform_real_distribution<double> ue(kE0, kE0 + 240 * kGsd), un(kN1 - 160 * kGsd, kN1), uz(0, 20);
  const int n = 3000;
  std::vector<Eigen::Vector3d> pos(n);
  for (auto& p : pos) p = {ue(rng), un(rng), uz(rng)};
  std::vector<MosaicTile> tiles;
  std::int64_t copies = 0;
  for (std::size_t k = 0; k < l.cells.size(); ++k) {
    const auto& c = l.cells[k];
    io::StoredModel m;
    m.utm_epsg = kEpsg;
    m.origin_utm_h = {std::round(c.centre_e), std::round(c.centre_n), 3.0 + double(k)};
    std::vector<int> inside;
    for (int i = 0; i < n; ++i) {
      const double e = pos[i].x(), nn = pos[i].y();
      if (e >= kE0 + c.c0 * kGsd && e < kE0 + c.c1 * kGsd && nn <= kN1 - c.r0 * kGsd && nn > kN1 - c.r1 * kGsd)
        inside.push_back(i);
    }
    m.surfels.Resize(int(inside.size()), 3);
    for (int j = 0; j < int(inside.size()); ++j) {
      const Eigen::Vector3d p = pos[inside[j]] - m.origin_utm_h;
      m.surfels.means_in_tile.row(j) = p.cast<float>().transpose();
      m.surfels.quats.row(j) << 1, 0, 0, 0;
      m.surfels.log_scales.row(j) << -1, -1;
      m.surfels.opacity_logits(j) = 2;
      m.surfels.features.row(j) << 0.5f, float(k), float(inside[j]);
    }
    copies += int(inside.size());
    const fs::path p = dir / ("model" + std::to_string(k) + ".h5");
    io::WriteModelHdf5(p, m);
    tiles.push_back({"t" + std::to_string(k), c.centre_e, c.centre_n, {}, p});
  }
  ASSERT_GT(copies, n);  // the overlaps hold copies
  const Eigen::Vector3d origin(kE0 + 60, kN1 - 40, 0);
  const auto stats = MergeGaussians(tiles, kEpsg, origin, dir / "merged.h5", dir / "merged.ply");
  EXPECT_EQ(stats.read, copies);
  EXPECT_EQ(stats.kept, n);
  const io::StoredModel merged = io::ReadModelHdf5(dir / "merged.h5");
  ASSERT_EQ(merged.surfels.size(), n);
  EXPECT_EQ(merged.origin_utm_h, origin);
  std::map<int, int> seen;
  const BisectorPartition part(tiles);
  for (int j = 0; j < n; ++j) {
    const int id = int(merged.surfels.features(j, 2));
    ++seen[id];
    const Eigen::Vector3d p = merged.surfels.means_in_tile.row(j).cast<double>().transpose() + origin;
    EXPECT_LT((p - pos[id]).norm(), 1e-2);
    // Kept from the tile whose centre is nearest.
    EXPECT_EQ(int(merged.surfels.features(j, 1)), part.Nearest(pos[id].x(), pos[id].y()));
  }
  ASSERT_EQ(int(seen.size()), n);
  for (const auto& [id, count] : seen) ASSERT_EQ(count, 1) << id;
  EXPECT_EQ(io::ReadModelPly(dir / "merged.ply").size(), n);
}

TEST(ModelStreamWriter, ACountOtherThanAnnouncedFailsAndLeavesNoFile) {
  const fs::path dir = Scratch("stream");
  splat::Surfels<float> s(5, 3);
  s.quats.setZero();
  s.quats.col(0).setOnes();
  s.means_in_tile.setZero();
  s.log_scales.setZero();
  s.opacity_logits.setZero();
  s.features.setConstant(0.5f);
  {
    io::ModelStreamWriter w(dir / "m.h5", dir / "m.ply", kEpsg, Eigen::Vector3d::Zero(), 10, 3, {});
    w.Append(s);
    const std::string e = testing::FileErrorOf([&] { w.Commit(); });
    EXPECT_NE(e.find("5 surfels written of the 10 announced"), std::string::npos) << e;
  }
  EXPECT_TRUE(fs::is_empty(dir));
  io::ModelStreamWriter w(dir / "m.h5", "", kEpsg, Eigen::Vector3d::Zero(), 10, 3, {});
  w.Append(s);
  w.Append(s);
  EXPECT_NE(testing::FileErrorOf([&] { w.Append(s); }).find("more than the 10"), std::string::npos);
  w.Commit();
  EXPECT_EQ(io::ReadModelHdf5(dir / "m.h5").surfels.size(), 10);
}

}  // namespace
}  // namespace satsplat::mosaic
