// A worker's depth map in satsplat's convention (worker::ToSatsplatDepth): depth kept, disparity reversed.

#include "worker/depth_maps.h"

#include <gtest/gtest.h>

#include <limits>

#include "util/error.h"

namespace satsplat::worker {
namespace {

io::Image Map(std::vector<float> values) {
  io::Image m(static_cast<int>(values.size()), 1, 1);
  m.data = std::move(values);
  return m;
}

// A delivery-sized image is refused before any worker call, naming its file and the per-tile way.
TEST(DepthMaps, ADeliverySizedImageIsRefusedNamingItsFile) {
  io::SatImage im;
  im.image_path = "/data/WV3_P001.TIL";
  im.width = 8000, im.height = 8000;
  EXPECT_NO_THROW(CheckDepthPictureSize(im));
  im.width = 40000, im.height = 40000;
  try {
    CheckDepthPictureSize(im);
    ADD_FAILURE() << "accepted";
  } catch (const FileError& e) {
    EXPECT_EQ(e.path(), "/data/WV3_P001.TIL");
    EXPECT_NE(std::string(e.what()).find("is 40000x40000 pixels"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("depth.worker"), std::string::npos) << e.what();
  }
}

TEST(ToSatsplatDepth, KeepsDepthAndReversesDisparityFromItsMaximum) {
  EXPECT_EQ(ToSatsplatDepth(Map({3.f, 1.f, 2.f}), DepthKind::kDepth).data, (std::vector<float>{3.f, 1.f, 2.f}));
  // Nearer (larger disparity) becomes smaller depth; the nearest pixel is at depth 0.
  EXPECT_EQ(ToSatsplatDepth(Map({3.f, 1.f, 2.5f}), DepthKind::kDisparity).data,
            (std::vector<float>{0.f, 2.f, 0.5f}));
}

TEST(ToSatsplatDepth, RefusesNonFiniteValuesAndOtherBandCounts) {
  EXPECT_THROW(ToSatsplatDepth(Map({1.f, std::numeric_limits<float>::quiet_NaN()}), DepthKind::kDisparity), Error);
  EXPECT_THROW(ToSatsplatDepth(io::Image(2, 2, 3), DepthKind::kDepth), Error);
}

}  // namespace
}  // namespace satsplat::worker
