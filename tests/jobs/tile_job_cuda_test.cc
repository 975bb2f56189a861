// The tile job on the CUDA backend against the CPU (ctest labels e2e, cuda; skipped without a device): a
// 200-iteration run's DSM within 0.02 m (mean absolute difference) of the CPU run's.

#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <string>

#include "compute/backend_choice.h"
#include "io/raster.h"
#include "jobs/tile_job.h"
#include "synth_scene.h"
#include "util/error.h"

namespace satsplat::jobs {
namespace {
namespace fs = std::filesystem;

constexpr double kMaxMeanDsmDifferenceM = 0.02;

TileJobOptions Options(const testing::SynthScene& scene, const std::string& backend) {
  TileJobOptions o;
  o.dataset = scene.dir;
  o.out = fs::temp_directory_path() / ("satsplat_job_cuda_" + backend + "_" + std::to_string(::getpid()));
  fs::remove_all(o.out);
  o.config.initialise.dsm = scene.init_dsm.string();
  o.config.optimise.iterations = 200;
  o.config.optimise.densification.every = 20;
  o.config.optimise.densification.start = 20;
  o.config.optimise.densification.stop = 100;
  o.config.job.checkpoint_every = 100;
  o.config.refine.enabled = false;
  o.config.exports.renders = false;
  o.config.compute.backend = backend;
  return o;
}

TEST(TileJobCuda, A200IterationRunsDsmIsTheCpusWithinTwoCentimetres) {
  try {
    (void)compute::SelectBackend(compute::BackendChoice::kCuda, -1);
  } catch (const Error& e) {
    GTEST_SKIP() << e.what();
  }
  const testing::SynthScene scene = testing::MakeSynthScene("job_cuda", "tiny", 11);
  const TileJobResult cpu = RunTileJob(Options(scene, "cpu"));
  const TileJobResult gpu = RunTileJob(Options(scene, "cuda"));
  ASSERT_TRUE(cpu.complete && gpu.complete);
  const io::Image a = io::RasterFile(cpu.dsm).Read(), b = io::RasterFile(gpu.dsm).Read();
  ASSERT_EQ(a.data.size(), b.data.size());
  const double nodata = io::RasterFile(cpu.dsm).nodata().value_or(NAN);
  double sum = 0;
  std::size_t n = 0;
  for (std::size_t k = 0; k < a.data.size(); ++k) {
    if (!std::isfinite(a.data[k]) || !std::isfinite(b.data[k]) || a.data[k] == nodata || b.data[k] == nodata)
      continue;
    sum += std::abs(double(a.data[k]) - double(b.data[k]));
    ++n;
  }
  ASSERT_GT(n, a.data.size() / 2);
  EXPECT_LT(sum / double(n), kMaxMeanDsmDifferenceM);
}

}  // namespace
}  // namespace satsplat::jobs
