#include "jobs/checkpoint.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <limits>
#include <map>
#include <string>

#include "io/model_arrays.h"
#include "io/model_store.h"
#include "test_main.h"
#include "test_util.h"
#include "util/error.h"
#include "util/rng.h"

namespace satsplat::jobs {
namespace {
namespace fs = std::filesystem;

fs::path FreshDir(const std::string& name) { return testing::FreshDir("checkpoint", name); }

// A trainer state with every field set to values that would show a lost bit: random surfels, radiometry and
// offsets, Adam groups of the trainer's names (moments of extreme magnitudes, a learning rate that "%.6g" would
// round), an RNG state, a shuffled order.
optim::TrainerState RandomState(int surfels, int channels, int images) {
  Rng rng(satsplat::testing::TestSeed());
  optim::TrainerState s;
  s.iteration = 1234;
  s.initial_surfels = surfels + 17;
  auto& sf = s.model.surfels;
  sf.Resize(surfels, channels);
  for (int i = 0; i < surfels; ++i) {
    for (int k = 0; k < 3; ++k) sf.means_in_tile(i, k) = float(rng.Uniform(-128, 128));
    for (int k = 0; k < 4; ++k) sf.quats(i, k) = float(rng.Uniform(-2, 2));
    for (int k = 0; k < 2; ++k) sf.log_scales(i, k) = float(rng.Uniform(-4, 1));
    sf.opacity_logits(i) = float(rng.Uniform(-6, 6));
    for (int c = 0; c < channels; ++c) sf.features(i, c) = float(rng.Uniform(0, 1));
  }
  for (int j = 0; j < images; ++j) {
    splat::Radiometry r;
    for (int a = 0; a < 3; ++a) {
      for (int b = 0; b < 3; ++b) r.gain(a, b) = rng.Uniform(-1, 2);
      r.bias(a) = rng.Uniform(-0.1, 0.1);
      r.ambient(a) = rng.Uniform(0, 1);
    }
    s.model.radiometry.push_back(r);
    s.model.camera_offsets_px.emplace_back(rng.Uniform(-3, 3), rng.Uniform(-3, 3));
  }
  for (const std::string name : {"means", "quats", "features", "gain/0", "offset/2"}) {
    optim::AdamGroup g;
    g.learning_rate = rng.Uniform(1e-5, 1e-2);
    g.step = long(rng.Integer(0, 1 << 20));
    for (int k = 0; k < 3 * surfels; ++k) {
      g.m.push_back(rng.Normal(0, 1e-3));
      g.v.push_back(rng.Uniform(0, 1) * 1e-300);
    }
    s.groups.emplace_back(name, std::move(g));
  }
  s.groups[0].second.m[0] = std::numeric_limits<double>::denorm_min();
  s.groups[0].second.v[0] = std::numeric_limits<double>::max();
  Rng engine(satsplat::testing::TestSeed() + 1);
  engine.Uniform(0, 1);
  s.rng_state = engine.State();
  for (int k = 0; k < 2 * images; ++k) s.order.push_back(int(rng.Integer(0, images - 1)));
  s.order_pos = 3;
  return s;
}

void ExpectEqual(const optim::TrainerState& a, const optim::TrainerState& b) {
  EXPECT_EQ(a.iteration, b.iteration);
  EXPECT_EQ(a.initial_surfels, b.initial_surfels);
  const auto& sa = a.model.surfels;
  const auto& sb = b.model.surfels;
  ASSERT_EQ(sa.size(), sb.size());
  ASSERT_EQ(sa.channels(), sb.channels());
  EXPECT_EQ(sa.means_in_tile, sb.means_in_tile);
  EXPECT_EQ(sa.quats, sb.quats);
  EXPECT_EQ(sa.log_scales, sb.log_scales);
  EXPECT_EQ(sa.opacity_logits, sb.opacity_logits);
  EXPECT_EQ(sa.features, sb.features);
  ASSERT_EQ(a.model.radiometry.size(), b.model.radiometry.size());
  ASSERT_EQ(a.model.camera_offsets_px.size(), b.model.camera_offsets_px.size());
  for (std::size_t j = 0; j < a.model.radiometry.size(); ++j) {
    EXPECT_EQ(a.model.radiometry[j].gain, b.model.radiometry[j].gain) << j;
    EXPECT_EQ(a.model.radiometry[j].bias, b.model.radiometry[j].bias) << j;
    EXPECT_EQ(a.model.radiometry[j].ambient, b.model.radiometry[j].ambient) << j;
    EXPECT_EQ(a.model.camera_offsets_px[j], b.model.camera_offsets_px[j]) << j;
  }
  ASSERT_EQ(a.groups.size(), b.groups.size());
  for (std::size_t k = 0; k < a.groups.size(); ++k) {
    EXPECT_EQ(a.groups[k].first, b.groups[k].first) << "groups keep the trainer's order";
    EXPECT_EQ(a.groups[k].second.learning_rate, b.groups[k].second.learning_rate) << a.groups[k].first;
    EXPECT_EQ(a.groups[k].second.step, b.groups[k].second.step) << a.groups[k].first;
    EXPECT_EQ(a.groups[k].second.m, b.groups[k].second.m) << a.groups[k].first;
    EXPECT_EQ(a.groups[k].second.v, b.groups[k].second.v) << a.groups[k].first;
  }
  EXPECT_EQ(a.rng_state, b.rng_state);
  EXPECT_EQ(a.order, b.order);
  EXPECT_EQ(a.order_pos, b.order_pos);
}

TEST(Checkpoint, RoundTripIsExact) {
  const fs::path dir = FreshDir("roundtrip");
  const optim::TrainerState s = RandomState(37, 5, 4);
  WriteCheckpoint(dir / "checkpoint.h5", s);
  EXPECT_EQ(std::distance(fs::directory_iterator(dir), fs::directory_iterator()), 1) << "temporary left behind";
  ExpectEqual(ReadCheckpoint(dir / "checkpoint.h5"), s);

  // No surfels, no images, no groups.
  optim::TrainerState empty;
  empty.model.surfels.Resize(0, 3);
  WriteCheckpoint(dir / "empty.h5", empty);
  ExpectEqual(ReadCheckpoint(dir / "empty.h5"), empty);
}

// The model inside a checkpoint has the model's dataset names (docs/formats.md, "Checkpoint").
TEST(Checkpoint, StoresTheModelUnderTheModelsDatasetNames) {
  const fs::path dir = FreshDir("names");
  WriteCheckpoint(dir / "checkpoint.h5", RandomState(5, 3, 2));
  std::map<std::string, io::NamedArray> arrays;
  std::map<std::string, std::string> attrs;
  io::ReadArraysHdf5(dir / "checkpoint.h5", &arrays, &attrs);
  for (const char* name : io::kSurfelDatasets) EXPECT_EQ(arrays.count(name), 1u) << name;
  for (const char* name : io::kImageParameterDatasets) EXPECT_EQ(arrays.count(name), 1u) << name;
  EXPECT_EQ(arrays.at(io::kMeansDataset).dims, (std::vector<std::int64_t>{5, 3}));
  EXPECT_EQ(arrays.at(io::kOpacityLogitsDataset).dims, (std::vector<std::int64_t>{5}));
  EXPECT_EQ(arrays.at(io::kGainDataset).dims, (std::vector<std::int64_t>{2, 3, 3}));
  EXPECT_EQ(arrays.at(io::kCameraOffsetsDataset).dims, (std::vector<std::int64_t>{2, 2}));
}

TEST(Checkpoint, BadFilesNameTheFileAndTheProblem) {
  const fs::path dir = FreshDir("bad");
  const fs::path good = dir / "good.h5";
  WriteCheckpoint(good, RandomState(6, 3, 2));
  std::map<std::string, io::NamedArray> arrays;
  std::map<std::string, std::string> attrs;
  io::ReadArraysHdf5(good, &arrays, &attrs);

  const fs::path missing = dir / "missing.h5";
  EXPECT_EQ(testing::FileErrorOf([&] { ReadCheckpoint(missing); }), missing.string() + ": no such file");

  // A missing model dataset, a missing optimiser moment, a missing attribute.
  const fs::path no_quats = dir / "no_quats.h5";
  auto without_quats = arrays;
  without_quats.erase(io::kQuatsDataset);
  io::WriteArraysHdf5(no_quats, without_quats, attrs);
  EXPECT_EQ(testing::FileErrorOf([&] { ReadCheckpoint(no_quats); }),
            no_quats.string() + ": checkpoint has no array 'surfels/quats'");

  const fs::path no_moment = dir / "no_moment.h5";
  auto without_moment = arrays;
  without_moment.erase("adam/features/v");
  io::WriteArraysHdf5(no_moment, without_moment, attrs);
  EXPECT_EQ(testing::FileErrorOf([&] { ReadCheckpoint(no_moment); }),
            no_moment.string() + ": checkpoint has no array 'adam/features/v'");

  const fs::path no_rng = dir / "no_rng.h5";
  auto without_rng = attrs;
  without_rng.erase("rng_state");
  io::WriteArraysHdf5(no_rng, arrays, without_rng);
  EXPECT_EQ(testing::FileErrorOf([&] { ReadCheckpoint(no_rng); }),
            no_rng.string() + ": checkpoint has no attribute 'rng_state'");

  // Arrays that disagree: one radiometry bias fewer than gains.
  const fs::path lengths = dir / "lengths.h5";
  auto short_bias = arrays;
  short_bias[io::kBiasDataset] = io::NamedArray{{1, 3}, {0, 0, 0}};
  io::WriteArraysHdf5(lengths, short_bias, attrs);
  EXPECT_EQ(testing::FileErrorOf([&] { ReadCheckpoint(lengths); }),
            lengths.string() +
                ": inconsistent lengths: dataset 'images/radiometry/bias' has 1 rows but 'images/radiometry/gain' "
                "has 2");

  // A number attribute that is not one.
  const fs::path bad_number = dir / "bad_number.h5";
  auto bad_iteration = attrs;
  bad_iteration["iteration"] = "12x";
  io::WriteArraysHdf5(bad_number, arrays, bad_iteration);
  EXPECT_EQ(testing::FileErrorOf([&] { ReadCheckpoint(bad_number); }),
            bad_number.string() + ": checkpoint attribute 'iteration' is not a number: '12x'");

  // A checkpoint of the older array names (surfels/means, radiometry/gain, ...) is refused, saying so.
  const fs::path old = dir / "old.h5";
  auto old_names = arrays;
  old_names["surfels/means"] = old_names.at(io::kMeansDataset);
  old_names.erase(io::kMeansDataset);
  io::WriteArraysHdf5(old, old_names, attrs);
  EXPECT_EQ(testing::FileErrorOf([&] { ReadCheckpoint(old); }),
            old.string() +
                ": checkpoint has the array names of an older satsplat ('surfels/means', not "
                "'surfels/means_in_tile'); delete it to restart the stage from its start");

  // A model file is not a checkpoint.
  const fs::path model = dir / "model.h5";
  io::StoredModel m;
  m.surfels.Resize(0, 3);
  io::WriteModelHdf5(model, m);
  EXPECT_EQ(testing::FileErrorOf([&] { ReadCheckpoint(model); }),
            model.string() + ": not a satsplat-arrays file (format 'satsplat-model')");
}

}  // namespace
}  // namespace satsplat::jobs
