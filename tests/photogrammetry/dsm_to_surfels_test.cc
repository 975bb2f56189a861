#include "photogrammetry/dsm_to_surfels.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <cmath>
#include <filesystem>
#include <map>

#include "test_main.h"
#include "test_util.h"
#include "util/error.h"

namespace satsplat::photogrammetry {
namespace {
namespace fs = std::filesystem;

constexpr double kGsd = 0.5;
constexpr float kNodata = -9999.0f;

DsmGrid FlatGrid(int width, int height, float z) {
  DsmGrid g;
  g.dsm = io::Image(width, height, 1, z);
  g.x0 = -10.0;
  g.y0 = 12.0;
  g.gsd = kGsd;
  g.nodata = kNodata;
  return g;
}

// Ground at 0 with a box building of height 10 m over rows and cols [15, 24].
constexpr int kBoxLo = 15, kBoxHi = 24;
constexpr float kBoxHeight = 10.0f;
DsmGrid BoxGrid() {
  DsmGrid g = FlatGrid(40, 40, 0.0f);
  for (int r = kBoxLo; r <= kBoxHi; ++r)
    for (int c = kBoxLo; c <= kBoxHi; ++c) g.dsm.at(0, r, c) = kBoxHeight;
  return g;
}

DsmToSurfelsOptions Options() {
  DsmToSurfelsOptions o;
  o.seed = satsplat::testing::TestSeed();
  return o;
}

// The cell whose footprint holds a surfel's (x, y).
std::pair<int, int> CellOf(const DsmGrid& g, const splat::Surfels<float>& s, int i) {
  const int col = static_cast<int>(std::lround((s.means_in_tile(i, 0) - g.x0) / g.gsd));
  const int row = static_cast<int>(std::lround((g.y0 - s.means_in_tile(i, 1)) / g.gsd));
  return {row, col};
}

Eigen::Vector3d NormalOf(const splat::Surfels<float>& s, int i) {
  const Eigen::Quaterniond q(s.quats(i, 0), s.quats(i, 1), s.quats(i, 2), s.quats(i, 3));
  return q.normalized().toRotationMatrix().col(2);
}

TEST(DsmToSurfels, FlatDsmGivesOneSurfelPerCellFacingUpAtTheSpacing) {
  const DsmGrid g = FlatGrid(20, 15, 3.0f);
  const DsmToSurfelsOptions o = Options();
  const splat::Surfels<float> s = DsmToSurfels(g, o);
  ASSERT_EQ(s.size(), 20 * 15);
  ASSERT_EQ(s.channels(), 3);
  std::map<std::pair<int, int>, int> per_cell;
  for (int i = 0; i < s.size(); ++i) {
    const auto cell = CellOf(g, s, i);
    ++per_cell[cell];
    EXPECT_LE(std::abs(s.means_in_tile(i, 0) - g.X(cell.second)), 0.5 * kGsd + 1e-5);
    EXPECT_LE(std::abs(s.means_in_tile(i, 1) - g.Y(cell.first)), 0.5 * kGsd + 1e-5);
    EXPECT_FLOAT_EQ(s.means_in_tile(i, 2), 3.0f);
    EXPECT_NEAR(NormalOf(s, i).z(), 1.0, 1e-6);
    EXPECT_NEAR(std::exp(s.log_scales(i, 0)), kDefaultScalePerSpacing * kGsd, 1e-6);
    EXPECT_EQ(s.log_scales(i, 0), s.log_scales(i, 1));
    EXPECT_NEAR(1.0 / (1.0 + std::exp(-s.opacity_logits(i))), kDefaultInitialOpacity, 1e-6);
    EXPECT_EQ(s.features.row(i), Eigen::RowVector3f::Constant(0.5f));
  }
  EXPECT_EQ(per_cell.size(), 20u * 15u);
  EXPECT_NO_THROW(s.Check());
}

TEST(DsmToSurfels, FacadesGetMoreSurfelsWithHorizontalNormals) {
  const DsmGrid g = BoxGrid();
  const splat::Surfels<float> s = DsmToSurfels(g, Options());
  std::map<std::pair<int, int>, int> per_cell;
  double facade_normal_z = 0;
  int facade_samples = 0;
  for (int i = 0; i < s.size(); ++i) {
    const auto [row, col] = CellOf(g, s, i);
    ++per_cell[{row, col}];
    // West facade, away from the corners: the roof edge (col 15) and the ground before it (col 14).
    if (row > kBoxLo + 1 && row < kBoxHi - 1 && (col == kBoxLo || col == kBoxLo - 1)) {
      const Eigen::Vector3d n = NormalOf(s, i);
      facade_normal_z += n.z();
      ++facade_samples;
      EXPECT_LT(n.x(), -0.9) << "facing west, out of the building";
    }
  }
  ASSERT_GT(facade_samples, 0);
  EXPECT_LT(facade_normal_z / facade_samples, 0.15) << "near-horizontal facade normals";
  // Average per cell on the facade ring against the flat ground far away and the flat roof.
  double ring = 0, flat = 0;
  int ring_cells = 0, flat_cells = 0;
  for (int r = 0; r < g.dsm.height; ++r) {
    for (int c = 0; c < g.dsm.width; ++c) {
      const auto it = per_cell.find({r, c});
      const int n = it == per_cell.end() ? 0 : it->second;
      const bool on_ring = (r >= kBoxLo - 1 && r <= kBoxHi + 1 && c >= kBoxLo - 1 && c <= kBoxHi + 1) &&
                           !(r > kBoxLo && r < kBoxHi && c > kBoxLo && c < kBoxHi);
      const bool far = r < kBoxLo - 3 || r > kBoxHi + 3 || c < kBoxLo - 3 || c > kBoxHi + 3;
      if (on_ring) {
        ring += n;
        ++ring_cells;
      } else if (far) {
        flat += n;
        ++flat_cells;
      }
    }
  }
  EXPECT_NEAR(flat / flat_cells, 1.0, 1e-9);
  EXPECT_GT(ring / ring_cells, 5.0);
  EXPECT_LE(ring / ring_cells, kDefaultMaxSamplesPerCell);
}

TEST(DsmToSurfels, PositionsStayInTheCellAndBetweenTheNeighbourHeights) {
  DsmGrid g = BoxGrid();
  g.dsm.at(0, 20, 30) = 4.0f;  // a lone pole
  const splat::Surfels<float> s = DsmToSurfels(g, Options());
  double low_wall = 1e9, high_wall = -1e9;
  for (int i = 0; i < s.size(); ++i) {
    const auto [row, col] = CellOf(g, s, i);
    ASSERT_TRUE(g.Valid(row, col));
    EXPECT_LE(std::abs(s.means_in_tile(i, 0) - g.X(col)), 0.5 * kGsd + 1e-5);
    EXPECT_LE(std::abs(s.means_in_tile(i, 1) - g.Y(row)), 0.5 * kGsd + 1e-5);
    float lo = g.dsm.at(0, row, col), hi = lo;
    for (const auto& [dr, dc] : {std::pair{0, 1}, {0, -1}, {1, 0}, {-1, 0}}) {
      if (!g.Valid(row + dr, col + dc)) continue;
      lo = std::min(lo, g.dsm.at(0, row + dr, col + dc));
      hi = std::max(hi, g.dsm.at(0, row + dr, col + dc));
    }
    EXPECT_GE(s.means_in_tile(i, 2), lo - 1e-5);
    EXPECT_LE(s.means_in_tile(i, 2), hi + 1e-5);
    if (row > kBoxLo + 1 && row < kBoxHi - 1 && (col == kBoxLo || col == kBoxLo - 1)) {
      low_wall = std::min<double>(low_wall, s.means_in_tile(i, 2));
      high_wall = std::max<double>(high_wall, s.means_in_tile(i, 2));
    }
  }
  // The west wall is covered from near the ground to near the roof.
  EXPECT_LT(low_wall, 0.2 * kBoxHeight);
  EXPECT_GT(high_wall, 0.8 * kBoxHeight);
}

TEST(DsmToSurfels, NodataCellsGetNone) {
  DsmGrid g = FlatGrid(12, 12, 1.0f);
  for (int r = 3; r < 7; ++r)
    for (int c = 2; c < 9; ++c) g.dsm.at(0, r, c) = kNodata;
  g.dsm.at(0, 0, 0) = std::numeric_limits<float>::quiet_NaN();
  const splat::Surfels<float> s = DsmToSurfels(g, Options());
  EXPECT_EQ(s.size(), 12 * 12 - 4 * 7 - 1);
  for (int i = 0; i < s.size(); ++i) {
    const auto [row, col] = CellOf(g, s, i);
    EXPECT_TRUE(g.Valid(row, col)) << row << " " << col;
    EXPECT_NEAR(NormalOf(s, i).z(), 1.0, 1e-6) << "nodata neighbours are skipped, not read as heights";
  }
}

TEST(FillDsmHoles, FillsEveryHoleWithinItsRimAndLeavesValidCellsAlone) {
  // A plane z = 0.2 col + 0.1 row with a 4 x 7 hole, a NaN corner and a hole at the border.
  DsmGrid g = FlatGrid(12, 12, 0.0f);
  for (int r = 0; r < 12; ++r)
    for (int c = 0; c < 12; ++c) g.dsm.at(0, r, c) = 0.2f * float(c) + 0.1f * float(r);
  const DsmGrid before = g;
  for (int r = 3; r < 7; ++r)
    for (int c = 2; c < 9; ++c) g.dsm.at(0, r, c) = kNodata;
  g.dsm.at(0, 0, 0) = std::numeric_limits<float>::quiet_NaN();
  g.dsm.at(0, 11, 5) = kNodata;
  EXPECT_EQ(FillDsmHoles(&g), 4 * 7 + 2);
  for (int r = 0; r < 12; ++r)
    for (int c = 0; c < 12; ++c) {
      ASSERT_TRUE(g.Valid(r, c)) << r << " " << c;
      const bool was_hole = (r >= 3 && r < 7 && c >= 2 && c < 9) || (r == 0 && c == 0) || (r == 11 && c == 5);
      if (!was_hole) {
        EXPECT_EQ(g.dsm.at(0, r, c), before.dsm.at(0, r, c));
      } else {
        // Means of neighbours stay within the rim's range and close to the plane (a mean of a plane's
        // neighbours is the plane except for the rounds' one-sided stencils).
        EXPECT_GE(g.dsm.at(0, r, c), 0.0f);
        EXPECT_LE(g.dsm.at(0, r, c), 0.2f * 11 + 0.1f * 11);
        EXPECT_NEAR(g.dsm.at(0, r, c), before.dsm.at(0, r, c), 0.5) << r << " " << c;
      }
    }
  // The filled grid samples surfels everywhere.
  EXPECT_GE(DsmToSurfels(g, Options()).size(), 12 * 12);
  // Nothing to fill, or nothing to fill from: unchanged.
  EXPECT_EQ(FillDsmHoles(&g), 0);
  DsmGrid empty = FlatGrid(5, 4, kNodata);
  EXPECT_EQ(FillDsmHoles(&empty), 0);
  EXPECT_FALSE(empty.Valid(2, 2));
}

TEST(DsmToSurfels, DeterministicForASeed) {
  const DsmGrid g = BoxGrid();
  DsmToSurfelsOptions o = Options();
  o.channels = 5;
  const splat::Surfels<float> a = DsmToSurfels(g, o);
  const splat::Surfels<float> b = DsmToSurfels(g, o);
  EXPECT_EQ(a.means_in_tile, b.means_in_tile);
  EXPECT_EQ(a.quats, b.quats);
  EXPECT_EQ(a.log_scales, b.log_scales);
  EXPECT_EQ(a.features.cols(), 5);
  o.seed += 1;
  const splat::Surfels<float> c = DsmToSurfels(g, o);
  EXPECT_FALSE(c.size() == a.size() && c.means_in_tile == a.means_in_tile);
}

TEST(DsmToSurfels, OptionsAreChecked) {
  DsmToSurfelsOptions o;
  o.initial_opacity = 1.0;
  EXPECT_THROW(o.Check(), Error);
  o = DsmToSurfelsOptions{};
  o.max_samples_per_cell = 0;
  EXPECT_THROW(o.Check(), Error);
}

// ---------------------------------------------------------------------------------------------------------------
// Ground candidates
// ---------------------------------------------------------------------------------------------------------------

// BoxGrid plus an interpolated occlusion strip: south of the box (rows below kBoxHi) the height falls 1 m per
// metre (45 deg) for 6 m, then drops to the ground, as a stereo DSM interpolates the strip one image does not see.
constexpr int kStripCells = 12;  // 6 m at 0.5 m
DsmGrid BoxWithStripGrid() {
  DsmGrid g = FlatGrid(48, 48, 0.0f);
  for (int r = kBoxLo; r <= kBoxHi; ++r)
    for (int c = kBoxLo; c <= kBoxHi; ++c) g.dsm.at(0, r, c) = kBoxHeight;
  for (int k = 1; k <= kStripCells; ++k)
    for (int c = kBoxLo; c <= kBoxHi; ++c) g.dsm.at(0, kBoxHi + k, c) = float(kBoxHeight - k * kGsd);
  return g;
}

TEST(GroundCandidates, LocalGroundIsTheGroundBesideABuildingAndIgnoresAPit) {
  DsmGrid g = BoxWithStripGrid();
  GroundCandidateOptions o;
  // Noise-like ripple on the ground (+-0.3 m) and one 8 m deep pit next to the strip.
  for (int r = 0; r < g.dsm.height; ++r)
    for (int c = 0; c < g.dsm.width; ++c)
      if (g.dsm.at(0, r, c) == 0.0f) g.dsm.at(0, r, c) = 0.3f * float(((r * 7 + c * 3) % 5) - 2) / 2;
  g.dsm.at(0, kBoxHi + 4, kBoxHi + 2) = -8.0f;
  for (int k = 1; k <= kStripCells; ++k) {
    const double ground = LocalGroundLevel(g, kBoxHi + k, (kBoxLo + kBoxHi) / 2, o);
    EXPECT_NEAR(ground, 0.0, 0.31) << "strip cell " << k;
  }
  // On open ground the level is the ground's own, within its ripple.
  EXPECT_NEAR(LocalGroundLevel(g, 3, 3, o), 0.0, 0.31);
  // The minimum instead of a band above a low quantile would follow the pit.
  GroundCandidateOptions min_only = o;
  min_only.ground_quantile = 0;
  min_only.ground_band_m = 0;
  EXPECT_LT(LocalGroundLevel(g, kBoxHi + 4, kBoxHi, min_only), -7.0);
}

TEST(GroundCandidates, OneFlatSurfelAtTheGroundUnderEachSteepRaisedCell) {
  const DsmGrid g = BoxWithStripGrid();
  GroundCandidateOptions o;
  const auto s = GroundCandidates(g, o).surfels;
  ASSERT_GT(s.size(), 0);
  std::map<std::pair<int, int>, int> seen;
  for (int i = 0; i < s.size(); ++i) {
    const auto [row, col] = CellOf(g, s, i);
    ++seen[{row, col}];
    // The cell qualifies: steep enough and raised enough above the ground (0 here).
    EXPECT_LE(CellGeometry(g, row, col).normal.z(), std::cos(o.min_slope_deg * M_PI / 180) + 1e-9);
    EXPECT_GE(g.dsm.at(0, row, col), o.min_height_m);
    EXPECT_NEAR(s.means_in_tile(i, 0), g.X(col), 1e-5);
    EXPECT_NEAR(s.means_in_tile(i, 1), g.Y(row), 1e-5);
    EXPECT_NEAR(s.means_in_tile(i, 2), 0.0, 1e-6);
    EXPECT_NEAR(NormalOf(s, i).z(), 1.0, 1e-6);
    EXPECT_NEAR(1 / (1 + std::exp(-double(s.opacity_logits(i)))), o.opacity, 1e-6);
    EXPECT_NEAR(std::exp(double(s.log_scales(i, 0))), o.scale_per_spacing * kGsd, 1e-6);
  }
  for (const auto& [cell, count] : seen) EXPECT_EQ(count, 1);
  // Every strip cell high enough gets one (its slope is 45 deg), except at the strip's ends where the
  // central difference sees the flat neighbour on one side.
  const int mid = (kBoxLo + kBoxHi) / 2;
  for (int k = 1; k <= kStripCells; ++k) {
    const bool raised = kBoxHeight - k * kGsd >= o.min_height_m;
    EXPECT_EQ(seen.count({kBoxHi + k, mid}), raised ? 1u : 0u) << "strip row " << k;
  }
  // None on the flat roof or on the open ground.
  EXPECT_EQ(seen.count({(kBoxLo + kBoxHi) / 2, mid}), 0u);
  EXPECT_EQ(seen.count({3, 3}), 0u);
  // A slope threshold steeper than the strip's 45 deg leaves the strip's inside without candidates.
  GroundCandidateOptions steep = o;
  steep.min_slope_deg = 50;
  const auto few = GroundCandidates(g, steep).surfels;
  EXPECT_LT(few.size(), s.size());
  for (int i = 0; i < few.size(); ++i) {
    const auto [row, col] = CellOf(g, few, i);
    EXPECT_FALSE(row > kBoxHi + 1 && row < kBoxHi + kStripCells && col > kBoxLo && col < kBoxHi)
        << "cell " << row << "," << col << " inside the 45 deg strip";
  }
}

TEST(GroundCandidates, OptionsAreChecked) {
  GroundCandidateOptions o;
  o.opacity = 1.0;
  EXPECT_THROW(o.Check(), Error);
  o = GroundCandidateOptions{};
  o.window_m = 0;
  EXPECT_THROW(o.Check(), Error);
  o = GroundCandidateOptions{};
  o.min_slope_deg = 90;
  EXPECT_THROW(GroundCandidates(BoxGrid(), o), Error);
}

// ---------------------------------------------------------------------------------------------------------------
// Reading a DSM GeoTIFF into the tile frame
// ---------------------------------------------------------------------------------------------------------------

fs::path FreshDir(const std::string& name) {
  const fs::path d = fs::temp_directory_path() / ("satsplat_dsm_to_surfels_" + name);
  fs::remove_all(d);
  fs::create_directories(d);
  return d;
}

constexpr double kE0 = 435000.0, kN0 = 3354000.0, kH0 = -20.0;

// A 30 x 20 DSM at 0.5 m whose upper-left corner is (E0 - 5, N0 + 4); value = 10 + col.
fs::path WriteDsm(const fs::path& dir, int epsg,
                  std::array<double, 6> gt = {kE0 - 5, kGsd, 0, kN0 + 4, 0, -kGsd}) {
  io::Image img(30, 20, 1);
  for (int r = 0; r < img.height; ++r)
    for (int c = 0; c < img.width; ++c) img.at(0, r, c) = float(10 + c);
  img.at(0, 2, 3) = kNodata;
  io::GeoTiffOptions o;
  o.nodata = kNodata;
  o.georeference = io::GeoReference{gt, epsg, ""};
  const fs::path path = dir / "dsm.tif";
  io::WriteGeoTiff(path, img, o);
  return path;
}

using testing::FileErrorOf;

TEST(ReadDsmInTileFrame, PlacesTheGridInTheFrame) {
  const fs::path path = WriteDsm(FreshDir("read"), 32617);
  const geo::TileFrame frame(geo::UtmZone{17, true}, Eigen::Vector3d(kE0, kN0, kH0));
  const DsmGrid g = ReadDsmInTileFrame(path, frame);
  EXPECT_EQ(g.dsm.width, 30);
  EXPECT_EQ(g.dsm.height, 20);
  EXPECT_DOUBLE_EQ(g.gsd, kGsd);
  EXPECT_DOUBLE_EQ(g.x0, -5 + 0.25);
  EXPECT_DOUBLE_EQ(g.y0, 4 - 0.25);
  EXPECT_FLOAT_EQ(g.dsm.at(0, 5, 7), float(10 + 7 - kH0));
  EXPECT_FALSE(g.Valid(2, 3));
  const Eigen::AlignedBox2d fp = FootprintOf(g);
  EXPECT_DOUBLE_EQ(fp.min().x(), -5);
  EXPECT_DOUBLE_EQ(fp.max().x(), 10);
  EXPECT_DOUBLE_EQ(fp.min().y(), -6);
  EXPECT_DOUBLE_EQ(fp.max().y(), 4);

  // Cropped to a box: the cells that intersect it.
  const DsmGrid c =
      ReadDsmInTileFrame(path, frame, Eigen::AlignedBox2d(Eigen::Vector2d(-4, -2), Eigen::Vector2d(1.2, 3)));
  EXPECT_EQ(c.dsm.width, 11);   // x from -4 to 1.5
  EXPECT_EQ(c.dsm.height, 10);  // y from -2 to 3
  EXPECT_DOUBLE_EQ(c.x0, -3.75);
  EXPECT_DOUBLE_EQ(c.y0, 2.75);
  EXPECT_FLOAT_EQ(c.dsm.at(0, 0, 0), float(10 + 2 - kH0));
}

TEST(ReadDsmInTileFrame, BadInputsNameTheFile) {
  const fs::path dir = FreshDir("bad");
  const fs::path path = WriteDsm(dir, 32617);
  const geo::TileFrame other_zone(geo::UtmZone{18, true}, Eigen::Vector3d(kE0, kN0, kH0));
  EXPECT_EQ(FileErrorOf([&] { ReadDsmInTileFrame(path, other_zone); }),
            path.string() + ": DSM CRS is EPSG:32617, expected EPSG:32618 (the tile frame's UTM zone 18N)");

  const geo::TileFrame frame(geo::UtmZone{17, true}, Eigen::Vector3d(kE0, kN0, kH0));
  const std::string not_covered = FileErrorOf([&] {
    ReadDsmInTileFrame(path, frame, Eigen::AlignedBox2d(Eigen::Vector2d(-4, -2), Eigen::Vector2d(12, 3)));
  });
  EXPECT_EQ(not_covered.rfind(path.string() + ": DSM covers x [-5.000, 10.000] y [-6.000, 4.000] m", 0), 0u)
      << not_covered;
  EXPECT_NE(not_covered.find("tile box x [-4.000, 12.000]"), std::string::npos) << not_covered;

  const fs::path rotated_dir = FreshDir("rotated");
  const fs::path rotated = WriteDsm(rotated_dir, 32617, {kE0, kGsd, 0.1, kN0, 0.1, -kGsd});
  EXPECT_NE(
      FileErrorOf([&] { ReadDsmInTileFrame(rotated, frame); }).find(rotated.string() + ": DSM grid is rotated"),
      std::string::npos);
  EXPECT_EQ(
      FileErrorOf([&] { ReadDsmInTileFrame(dir / "none.tif", frame); }).rfind((dir / "none.tif").string(), 0), 0u);
}

}  // namespace
}  // namespace satsplat::photogrammetry
