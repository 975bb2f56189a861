#include "io/model_store.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>

#include "io/hdf5_file.h"
#include "test_main.h"
#include "test_util.h"
#include "util/atomic_file.h"
#include "util/error.h"
#include "util/rng.h"

namespace satsplat::io {
namespace {
namespace fs = std::filesystem;

fs::path FreshDir(const std::string& name) { return testing::FreshDir("model_store", name); }

template <typename Fn>
std::string ErrorOf(Fn&& fn) {
  return testing::FileErrorOf(std::forward<Fn>(fn));
}

StoredModel RandomModel(int surfels, int channels, int images) {
  Rng rng(satsplat::testing::TestSeed());
  StoredModel m;
  m.utm_epsg = 32617;
  m.origin_utm_h = Eigen::Vector3d(435123.25, 3354890.5, -27.125);
  m.surfels.Resize(surfels, channels);
  for (int i = 0; i < surfels; ++i) {
    for (int k = 0; k < 3; ++k) m.surfels.means_in_tile(i, k) = float(rng.Uniform(-128, 128));
    for (int k = 0; k < 4; ++k) m.surfels.quats(i, k) = float(rng.Uniform(-2, 2));
    for (int k = 0; k < 2; ++k) m.surfels.log_scales(i, k) = float(rng.Uniform(-4, 1));
    m.surfels.opacity_logits(i) = float(rng.Uniform(-6, 6));
    for (int c = 0; c < channels; ++c) m.surfels.features(i, c) = float(rng.Uniform(0, 1));
  }
  for (int j = 0; j < images; ++j) {
    m.image_names.push_back("JAX_068_00" + std::to_string(j) + "_RGB");
    splat::Radiometry r;
    for (int a = 0; a < 3; ++a) {
      for (int b = 0; b < 3; ++b) r.gain(a, b) = rng.Uniform(-1, 2);
      r.bias(a) = rng.Uniform(-0.1, 0.1);
      r.ambient(a) = rng.Uniform(0, 1);
    }
    m.radiometry.push_back(r);
    m.camera_offsets_px.emplace_back(rng.Uniform(-3, 3), rng.Uniform(-3, 3));
  }
  m.attributes["satsplat_version"] = "0.1.0";
  m.attributes["iteration"] = "12000";
  m.attributes["config"] = "[optimise]\niterations = 12000\n";
  return m;
}

void ExpectBitwiseEqual(const splat::Surfels<float>& a, const splat::Surfels<float>& b) {
  ASSERT_EQ(a.size(), b.size());
  ASSERT_EQ(a.channels(), b.channels());
  EXPECT_EQ(a.means_in_tile, b.means_in_tile);
  EXPECT_EQ(a.quats, b.quats);
  EXPECT_EQ(a.log_scales, b.log_scales);
  EXPECT_EQ(a.opacity_logits, b.opacity_logits);
  EXPECT_EQ(a.features, b.features);
}

// A hand-made model file with the format attributes and the frame only, for the bad-input tests to add to.
Hdf5File ModelFileHead(const fs::path& path) {
  Hdf5File f = Hdf5File::Create(path);
  f.WriteAttribute("/", "format", kModelFormatName);
  f.WriteAttribute("/", "format_version", std::int64_t{kModelFormatVersion});
  f.WriteAttribute("/", "utm_epsg", std::int64_t{32617});
  f.WriteDataset<double>("frame/origin_utm_h", {3}, {0, 0, 0});
  return f;
}

TEST(ModelStore, Hdf5RoundTripIsBitwise) {
  const fs::path dir = FreshDir("roundtrip");
  const StoredModel m = RandomModel(257, 5, 3);
  WriteModelHdf5(dir / "model.h5", m);
  EXPECT_EQ(std::distance(fs::directory_iterator(dir), fs::directory_iterator()), 1) << "temporary left behind";
  const StoredModel back = ReadModelHdf5(dir / "model.h5");
  EXPECT_EQ(back.utm_epsg, m.utm_epsg);
  EXPECT_EQ(back.origin_utm_h, m.origin_utm_h);
  ExpectBitwiseEqual(back.surfels, m.surfels);
  EXPECT_EQ(back.image_names, m.image_names);
  ASSERT_EQ(back.radiometry.size(), 3u);
  for (std::size_t j = 0; j < 3; ++j) {
    EXPECT_EQ(back.radiometry[j].gain, m.radiometry[j].gain);
    EXPECT_EQ(back.radiometry[j].bias, m.radiometry[j].bias);
    EXPECT_EQ(back.radiometry[j].ambient, m.radiometry[j].ambient);
    EXPECT_EQ(back.camera_offsets_px[j], m.camera_offsets_px[j]);
  }
  EXPECT_EQ(back.attributes, m.attributes);
}

// The merge's first pass reads the frame, the channel count and the centres alone: the same values as the
// full read, and the same errors for the parts it reads.
TEST(ModelStore, PositionsAreTheFullReadsCentres) {
  const fs::path dir = FreshDir("positions");
  const StoredModel m = RandomModel(257, 5, 3);
  WriteModelHdf5(dir / "model.h5", m);
  const StoredPositions p = ReadModelPositionsHdf5(dir / "model.h5");
  EXPECT_EQ(p.utm_epsg, m.utm_epsg);
  EXPECT_EQ(p.origin_utm_h, m.origin_utm_h);
  EXPECT_EQ(p.channels, 5);
  EXPECT_EQ(p.means_in_tile, m.surfels.means_in_tile);

  StoredModel empty;
  empty.surfels.Resize(0, 3);
  WriteModelHdf5(dir / "empty.h5", empty);
  EXPECT_EQ(ReadModelPositionsHdf5(dir / "empty.h5").means_in_tile.rows(), 0);
  EXPECT_EQ(ReadModelPositionsHdf5(dir / "empty.h5").channels, 3);

  const fs::path text = dir / "text.h5";
  std::ofstream(text) << "not an HDF5 file\n";
  EXPECT_EQ(ErrorOf([&] { ReadModelPositionsHdf5(text); }), text.string() + ": not an HDF5 file");
  // Centres without features: the channel count is missing.
  const fs::path no_features = dir / "no_features.h5";
  {
    Hdf5File f = ModelFileHead(no_features);
    f.WriteDataset<float>("surfels/means_in_tile", {2, 3}, std::vector<float>(6, 0.f));
    f.WriteDataset<float>("surfels/features", {1, 3}, std::vector<float>(3, 0.f));
    f.Close();
  }
  EXPECT_EQ(ErrorOf([&] { ReadModelPositionsHdf5(no_features); }),
            no_features.string() +
                ": inconsistent lengths: dataset 'surfels/features' has 1 rows but 'surfels/means_in_tile' has 2");
  // A non-finite centre (the writer refuses one; a damaged or foreign file may hold it).
  const fs::path nan = dir / "nan.h5";
  {
    Hdf5File f = ModelFileHead(nan);
    f.WriteDataset<float>("surfels/means_in_tile", {2, 3},
                          {0, 0, 0, 1, std::numeric_limits<float>::quiet_NaN(), 2});
    f.WriteDataset<float>("surfels/features", {2, 3}, std::vector<float>(6, 0.f));
    f.Close();
  }
  EXPECT_EQ(ErrorOf([&] { ReadModelPositionsHdf5(nan); }),
            nan.string() + ": the surfel centres hold non-finite values");
}

TEST(ModelStore, EmptyModelRoundTrips) {
  const fs::path dir = FreshDir("empty");
  StoredModel m;
  m.surfels.Resize(0, 3);
  WriteModelHdf5(dir / "m.h5", m);
  const StoredModel back = ReadModelHdf5(dir / "m.h5");
  EXPECT_EQ(back.surfels.size(), 0);
  EXPECT_EQ(back.surfels.channels(), 3);
  EXPECT_TRUE(back.image_names.empty());
  EXPECT_TRUE(back.attributes.empty());
}

TEST(ModelStore, BadInputsNameTheFileAndTheProblem) {
  const fs::path dir = FreshDir("bad");
  const std::string missing = (dir / "missing.h5").string();
  EXPECT_EQ(ErrorOf([&] { ReadModelHdf5(missing); }), missing + ": no such file");

  const fs::path text = dir / "text.h5";
  std::ofstream(text) << "not an HDF5 file\n";
  EXPECT_EQ(ErrorOf([&] { ReadModelHdf5(text); }), text.string() + ": not an HDF5 file");

  const fs::path other = dir / "other.h5";
  {
    Hdf5File f = Hdf5File::Create(other);
    f.WriteDataset<float>("x", {1}, {1});
    f.Close();
  }
  EXPECT_EQ(ErrorOf([&] { ReadModelHdf5(other); }),
            other.string() + ": not a satsplat-model file (no 'format' attribute)");

  // A file with the schema of a future version.
  const fs::path future = dir / "future.h5";
  {
    Hdf5File f = Hdf5File::Create(future);
    f.WriteAttribute("/", "format", kModelFormatName);
    f.WriteAttribute("/", "format_version", std::int64_t{kModelFormatVersion + 1});
    f.Close();
  }
  EXPECT_EQ(ErrorOf([&] { ReadModelHdf5(future); }),
            future.string() + ": satsplat-model format version 2, this satsplat reads version 1");

  // Mismatched lengths: a model whose quats have one row fewer than its means.
  const fs::path lengths = dir / "lengths.h5";
  {
    Hdf5File f = ModelFileHead(lengths);
    f.WriteDataset<float>("surfels/means_in_tile", {2, 3}, std::vector<float>(6, 0.f));
    f.WriteDataset<float>("surfels/quats", {1, 4}, std::vector<float>(4, 0.f));
    f.Close();
  }
  EXPECT_EQ(ErrorOf([&] { ReadModelHdf5(lengths); }),
            lengths.string() +
                ": inconsistent lengths: dataset 'surfels/quats' has 1 rows but 'surfels/means_in_tile' has 2");

  // A missing dataset.
  const fs::path partial = dir / "partial.h5";
  {
    Hdf5File f = ModelFileHead(partial);
    f.Close();
  }
  EXPECT_EQ(ErrorOf([&] { ReadModelHdf5(partial); }), partial.string() + ": no dataset 'surfels/means_in_tile'");

  // Writing an inconsistent model fails before anything is written.
  StoredModel bad = RandomModel(10, 3, 2);
  bad.camera_offsets_px.pop_back();
  const fs::path bad_path = dir / "bad_write.h5";
  EXPECT_EQ(ErrorOf([&] { WriteModelHdf5(bad_path, bad); }),
            bad_path.string() + ": cannot write the model: 2 image names, 2 radiometries, 1 camera offsets");
  EXPECT_FALSE(fs::exists(bad_path));
}

TEST(ModelStore, PlyHeaderIsThe3dgsLayout) {
  const fs::path dir = FreshDir("ply_header");
  const StoredModel m = RandomModel(4, 3, 0);
  WriteModelPly(dir / "m.ply", m);
  const std::string bytes = ReadTextFile(dir / "m.ply");
  const std::size_t end = bytes.find("end_header\n");
  ASSERT_NE(end, std::string::npos);
  std::string header = bytes.substr(0, end);
  // Drop the comment lines, which carry the frame.
  std::string stripped;
  std::size_t pos = 0;
  while (pos < header.size()) {
    const std::size_t nl = header.find('\n', pos);
    const std::string line = header.substr(pos, nl - pos + 1);
    if (line.rfind("comment ", 0) != 0) stripped += line;
    pos = nl + 1;
  }
  EXPECT_EQ(stripped,
            "ply\nformat binary_little_endian 1.0\nelement vertex 4\n"
            "property float x\nproperty float y\nproperty float z\n"
            "property float nx\nproperty float ny\nproperty float nz\n"
            "property float f_dc_0\nproperty float f_dc_1\nproperty float f_dc_2\n"
            "property float opacity\n"
            "property float scale_0\nproperty float scale_1\nproperty float scale_2\n"
            "property float rot_0\nproperty float rot_1\nproperty float rot_2\nproperty float rot_3\n");
  EXPECT_NE(header.find("comment frame: tile frame of EPSG:32617"), std::string::npos);
  EXPECT_EQ(bytes.size() - end - std::strlen("end_header\n"), 4u * 17u * sizeof(float));

  // The derived fields of the first vertex: normal = third rotation column, f_dc, the thin third axis.
  float v[17];
  std::memcpy(v, bytes.data() + end + std::strlen("end_header\n"), sizeof v);
  const auto& s = m.surfels;
  const Eigen::Quaterniond q(s.quats(0, 0), s.quats(0, 1), s.quats(0, 2), s.quats(0, 3));
  const Eigen::Vector3d n = q.normalized().toRotationMatrix().col(2);
  for (int k = 0; k < 3; ++k) EXPECT_NEAR(v[3 + k], n(k), 1e-6);
  EXPECT_NEAR(v[6], (s.features(0, 0) - 0.5) / kShC0, 1e-5);
  EXPECT_NEAR(v[12], std::min(s.log_scales(0, 0), s.log_scales(0, 1)) + std::log(kPlyThinAxisRatio), 1e-5);
}

TEST(ModelStore, PlyRoundTripToFloatPrecision) {
  const fs::path dir = FreshDir("ply_roundtrip");
  const StoredModel m = RandomModel(100, 4, 0);
  WriteModelPly(dir / "m.ply", m);
  EXPECT_EQ(std::distance(fs::directory_iterator(dir), fs::directory_iterator()), 1) << "temporary left behind";
  const splat::Surfels<float> back = ReadModelPly(dir / "m.ply");
  ASSERT_EQ(back.size(), 100);
  ASSERT_EQ(back.channels(), 4);
  EXPECT_EQ(back.means_in_tile, m.surfels.means_in_tile);
  EXPECT_EQ(back.quats, m.surfels.quats);
  EXPECT_EQ(back.log_scales, m.surfels.log_scales);
  EXPECT_EQ(back.opacity_logits, m.surfels.opacity_logits);
  // Albedo goes through f_dc = (a - 0.5) / C0 and back.
  EXPECT_LT((back.features - m.surfels.features).cwiseAbs().maxCoeff(), 1e-6f);
  EXPECT_EQ(back.features.col(3), m.surfels.features.col(3));
}

TEST(ModelStore, PlyBadInputs) {
  const fs::path dir = FreshDir("ply_bad");
  StoredModel two_channels = RandomModel(3, 2, 0);
  EXPECT_EQ(ErrorOf([&] { WriteModelPly(dir / "two.ply", two_channels); }),
            (dir / "two.ply").string() +
                ": cannot write the PLY: 2 feature channels, the 3DGS layout needs albedo RGB (3)");
  const fs::path ascii = dir / "ascii.ply";
  std::ofstream(ascii) << "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nend_header\n1\n";
  EXPECT_EQ(ErrorOf([&] { ReadModelPly(ascii); }), ascii.string() + ": PLY format is not binary_little_endian");
  WriteModelPly(dir / "short.ply", RandomModel(3, 3, 0));
  const std::string bytes = ReadTextFile(dir / "short.ply");
  WriteTextAtomically(dir / "short.ply", bytes.substr(0, bytes.size() - 4));
  EXPECT_NE(ErrorOf([&] { ReadModelPly(dir / "short.ply"); }).find(": PLY is short: 3 vertices of 68 bytes"),
            std::string::npos);
  EXPECT_EQ(ErrorOf([&] { ReadModelPly(dir / "none.ply"); }), (dir / "none.ply").string() + ": no such file");
}

TEST(ModelStore, ArraysRoundTripWithNestedNames) {
  const fs::path dir = FreshDir("arrays");
  std::map<std::string, NamedArray> arrays;
  arrays["adam/means/m"] = NamedArray{{2, 3}, {1, 2, 3, 4, 5, 1.0 / 3.0}};
  arrays["adam/means/v"] = NamedArray{{2, 3}, {0, 0, 0, 0, 0, 1e-300}};
  arrays["step"] = NamedArray{{}, {1200}};
  arrays["empty"] = NamedArray{{0, 4}, {}};
  const std::map<std::string, std::string> attrs{{"iteration", "1200"}, {"rng", "12345 678"}};
  WriteArraysHdf5(dir / "ck.h5", arrays, attrs);
  std::map<std::string, NamedArray> back;
  std::map<std::string, std::string> back_attrs;
  ReadArraysHdf5(dir / "ck.h5", &back, &back_attrs);
  ASSERT_EQ(back.size(), arrays.size());
  for (const auto& [k, a] : arrays) {
    ASSERT_TRUE(back.count(k)) << k;
    EXPECT_EQ(back[k].dims, a.dims) << k;
    EXPECT_EQ(back[k].values, a.values) << k;
  }
  EXPECT_EQ(back_attrs, attrs);
  EXPECT_EQ(ErrorOf([&] { ReadModelHdf5(dir / "ck.h5"); }),
            (dir / "ck.h5").string() + ": not a satsplat-model file (format 'satsplat-arrays')");
  EXPECT_EQ(ErrorOf([&] {
              WriteArraysHdf5(dir / "x.h5", {{"a", NamedArray{{3}, {1}}}}, {});
            }),
            (dir / "x.h5").string() + ": array 'a' has 1 values for dimensions [3]");
}

}  // namespace
}  // namespace satsplat::io
