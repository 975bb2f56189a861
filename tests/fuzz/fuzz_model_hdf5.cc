// Fuzz target: the model reader (io::ReadModelHdf5), the file `render`, `mosaic` and a resumed job read. The
// HDF5 library parses the container; satsplat checks the schema, shapes and values.

#include "fuzz_target.h"
#include "io/model_store.h"

namespace satsplat::fuzz {

bool FuzzRead(const std::string& bytes) {
  const auto path = InputFile(bytes, ".h5");
  return Accepts([&] { (void)io::ReadModelHdf5(path); });
}

std::vector<std::string> FuzzSeeds() {
  io::StoredModel m;
  m.utm_epsg = 32617;
  m.origin_utm_h = {436000, 3350000, 10};
  m.surfels.Resize(3, 3);
  m.surfels.SetZero();
  for (int i = 0; i < 3; ++i) {
    m.surfels.means_in_tile.row(i) << float(i), 2.0f * float(i), 0.5f;
    m.surfels.quats.row(i) << 1.0f, 0.0f, 0.0f, 0.0f;
    m.surfels.features.row(i).setConstant(0.25f * float(i));
  }
  m.image_names = {"img_00"};
  m.radiometry.resize(1);
  m.camera_offsets_px = {Eigen::Vector2d(0.25, -0.5)};
  m.attributes = {{"iteration", "10"}};
  const auto path = InputFile("", ".seed.h5");
  io::WriteModelHdf5(path, m);
  return {ReadBytes(path)};
}

}  // namespace satsplat::fuzz
