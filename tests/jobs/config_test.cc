#include "jobs/config.h"

#include <gtest/gtest.h>

#include <filesystem>

#include "util/atomic_file.h"
#include "util/error.h"

namespace satsplat::jobs {
namespace {
namespace fs = std::filesystem;

std::string Message(const std::function<void()>& f) {
  try {
    f();
  } catch (const std::exception& e) {
    return e.what();
  }
  return "";
}

TEST(JobConfig, DefaultsAreThePapers) {
  const JobConfig c;
  EXPECT_EQ(c.optimise.iterations, 12000);
  EXPECT_EQ(c.optimise.depth_prior_iterations, 3000);
  EXPECT_TRUE(c.optimise.shadows);
  EXPECT_DOUBLE_EQ(c.optimise.weights.ssim, 0.2);
  EXPECT_DOUBLE_EQ(c.optimise.weights.shadow, 0.01);
  EXPECT_DOUBLE_EQ(c.optimise.lr.colors, 2.5e-3);
  EXPECT_DOUBLE_EQ(c.optimise.lr.opacities, 7.5e-2);
  EXPECT_DOUBLE_EQ(c.optimise.lr.means, 1e-2);     // metres; the paper's 2.5e-2 is in normalised units
  EXPECT_DOUBLE_EQ(c.optimise.lr.rotations, 0.0);  // held (docs/architecture.md); the paper's 1e-3 by --set
  EXPECT_TRUE(c.optimise.distortion_ndc);
  EXPECT_TRUE(c.initialise.fill_holes);
  EXPECT_TRUE(c.initialise.ground_candidates);  // satsplat's addition (docs/architecture.md)
  EXPECT_DOUBLE_EQ(c.initialise.ground_candidate_opacity, 0.7);
  EXPECT_DOUBLE_EQ(c.initialise.ground_upper_opacity, 0.3);
  EXPECT_DOUBLE_EQ(c.optimise.lr.means_final_ratio, 0.01);
  EXPECT_DOUBLE_EQ(c.optimise.densification.prune_opacity, 5e-3);
  EXPECT_EQ(c.optimise.densification.every, 100);
  EXPECT_DOUBLE_EQ(c.optimise.shadow_density, 0.4);
  c.Check();
}

TEST(JobConfig, SetOverridesAndValidates) {
  JobConfig c;
  c.Set("optimise.iterations=1500");
  c.Set("optimise.weights.shadow=0.02");
  c.Set("optimise.shadows=false");
  c.Set("initialise.dsm=/data/dsm.tif");
  c.Set("initialise.dsm=\"/data/a b.tif\"");
  EXPECT_EQ(c.optimise.iterations, 1500);
  EXPECT_DOUBLE_EQ(c.optimise.weights.shadow, 0.02);
  EXPECT_FALSE(c.optimise.shadows);
  EXPECT_EQ(c.initialise.dsm, "/data/a b.tif");
  EXPECT_NE(
      Message([&] { c.Set("optimise.iterashuns=3"); }).find("unknown configuration key 'optimise.iterashuns'"),
      std::string::npos);
  EXPECT_NE(Message([&] { c.Set("optimise.iterations=-5"); }).find("optimise.iterations"), std::string::npos);
  EXPECT_NE(Message([&] { c.Set("optimise.weights.ssim=1.5"); }).find("must be in [0, 1]"), std::string::npos);
  EXPECT_NE(Message([&] { c.Set("optimise.shadows=3"); }).find("expects true or false"), std::string::npos);
  EXPECT_TRUE(c.exports.fill_holes);  // the model DSMs' holes are filled by default (jobs/model_dsm.h)
  c.Set("export.fill_holes=false");
  EXPECT_FALSE(c.exports.fill_holes);
  EXPECT_NE(Message([&] { c.Set("export.fill_holes=nearest"); }).find("expects true or false"), std::string::npos);
  EXPECT_NE(Message([&] { c.Set("noequals"); }).find("key=value"), std::string::npos);
  c.Set("job.checkpoint_every=150");
  EXPECT_NE(Message([&] { c.Check(); }).find("multiple of optimise.densification.every"), std::string::npos);
}

// Ranges live in the options structs' Check() (util/options.h): the error names the full key and prints the value;
// checks that join two keys wait for the whole configuration, since the other key may still change.
TEST(JobConfig, OptionsCheckThemselvesAndNameTheKey) {
  JobConfig c;
  EXPECT_EQ(Message([&] { c.Set("optimise.weights.ssim=1.5"); }),
            "configuration key 'optimise.weights.ssim' must be in [0, 1], got 1.5");
  EXPECT_EQ(Message([&] { c.Set("export.dsm_gsd_m=0"); }),
            "configuration key 'export.dsm_gsd_m' must be in [0.01, 100], got 0");
  EXPECT_EQ(Message([&] { c.Set("initialise.ground_upper_opacity=1"); }),
            "configuration key 'initialise.ground_upper_opacity' must be in [0.01, 0.99], got 1");
  EXPECT_EQ(Message([&] { c.Set("optimise.lr.means=nan"); }),
            "configuration key 'optimise.lr.means' must be in [0, 10], got nan");
  EXPECT_NE(Message([&] { c.Set("optimise.iterations=9999999999"); }).find("expects an integer of at most"),
            std::string::npos);
  EXPECT_DOUBLE_EQ(c.optimise.weights.ssim, 0.2);  // refused values change nothing
  EXPECT_EQ(Message([&] { c.Set("stereo.bias_cauchy_px=-0.3"); }),
            "configuration key 'stereo.bias_cauchy_px' must be in [0, 100], got -0.3");
  EXPECT_DOUBLE_EQ(c.stereo.bias_cauchy_px, photogrammetry::BiasAdjustmentOptions{}.refine_loss_scale_px);
  c.Set("stereo.bias_cauchy_px=0");
  EXPECT_DOUBLE_EQ(c.stereo.bias_cauchy_px, 0.0);
  // zoom_min above zoom_max: accepted by Set (zoom_max may follow), refused by Check until it does.
  c.Set("optimise.refine.zoom_min=7");
  EXPECT_EQ(Message([&] { c.Check(); }),
            "configuration key 'optimise.refine.zoom_max' must be >= zoom_min (7), got 6");
  c.Set("optimise.refine.zoom_max=8");
  EXPECT_NO_THROW(c.Check());
  c.Set("optimise.densification.start=7000");
  EXPECT_NE(
      Message([&] { c.Check(); }).find("'optimise.densification.stop' must be >= densification.start (7000)"),
      std::string::npos);
}

TEST(JobConfig, LoadJobConfigAppliesTheFileThenTheSetsThenChecks) {
  const fs::path d = fs::temp_directory_path() / "satsplat_config_load_test";
  fs::remove_all(d);
  fs::create_directories(d);
  WriteTextAtomically(d / "job.toml", "[optimise]\niterations = 300\n[optimise.refine]\nzoom_min = 7.0\n");
  EXPECT_NE(Message([&] { LoadJobConfig(d / "job.toml", {}); }).find("'optimise.refine.zoom_max'"),
            std::string::npos);
  const JobConfig c = LoadJobConfig(d / "job.toml", {"optimise.refine.zoom_max=9", "optimise.iterations=400"});
  EXPECT_EQ(c.optimise.iterations, 400);
  EXPECT_DOUBLE_EQ(c.optimise.refine.zoom_max, 9.0);
  EXPECT_EQ(LoadJobConfig("", {}).ToToml(), JobConfig().ToToml());
}

TEST(JobConfig, TomlFileRoundTripAndErrorsNameTheFile) {
  const fs::path d = fs::temp_directory_path() / "satsplat_config_test";
  fs::remove_all(d);
  fs::create_directories(d);
  JobConfig c;
  c.Set("optimise.iterations=777");
  c.Set("optimise.refine.zoom_max=5.5");
  WriteTextAtomically(d / "job.toml", c.ToToml());
  JobConfig back;
  back.LoadToml(d / "job.toml");
  EXPECT_EQ(back.optimise.iterations, 777);
  EXPECT_DOUBLE_EQ(back.optimise.refine.zoom_max, 5.5);
  EXPECT_EQ(back.ToToml(), c.ToToml());

  WriteTextAtomically(d / "bad.toml", "[optimise]\niterations = \"many\"\n");
  std::string m = Message([&] {
    JobConfig x;
    x.LoadToml(d / "bad.toml");
  });
  EXPECT_NE(m.find((d / "bad.toml").string()), std::string::npos) << m;
  EXPECT_NE(m.find("optimise.iterations"), std::string::npos) << m;
  WriteTextAtomically(d / "unknown.toml", "[optimise.weights]\nshadows = 0.1\n");
  m = Message([&] {
    JobConfig x;
    x.LoadToml(d / "unknown.toml");
  });
  EXPECT_NE(m.find("unknown configuration key 'optimise.weights.shadows'"), std::string::npos) << m;
  WriteTextAtomically(d / "syntax.toml", "[optimise\n");
  m = Message([&] {
    JobConfig x;
    x.LoadToml(d / "syntax.toml");
  });
  EXPECT_NE(m.find("invalid TOML"), std::string::npos) << m;
}

// compute.*: where the job runs. Checked like every key, written to job.toml, but two configurations that differ
// only there are the same job (a job checkpointed on the CPU resumes on a GPU).
TEST(JobConfig, ComputeKeysAreCheckedAndDoNotMakeAnotherJob) {
  JobConfig c;
  EXPECT_EQ(c.compute.backend, "auto");
  EXPECT_EQ(Message([&] { c.Set("compute.backend=\"gpu\""); }),
            "configuration key 'compute.backend' expects auto, cpu or cuda, got 'gpu'");
  EXPECT_NE(Message([&] { c.Set("compute.gpu_memory_gb=-1"); }).find("'compute.gpu_memory_gb' must be in"),
            std::string::npos);
  const fs::path d = fs::temp_directory_path() / "satsplat_config_compute_test";
  fs::remove_all(d);
  fs::create_directories(d);
  WriteTextAtomically(d / "job.toml", c.ToToml());
  EXPECT_NE(c.ToToml().find("[compute]"), std::string::npos);
  EXPECT_EQ(c.ResultToml().find("[compute]"), std::string::npos);
  JobConfig elsewhere = c;
  elsewhere.Set("compute.backend=\"cpu\"");
  elsewhere.Set("compute.gpu_memory_gb=20");
  EXPECT_TRUE(SameJobConfiguration(d / "job.toml", elsewhere));
  JobConfig other = c;
  other.Set("optimise.iterations=100");
  EXPECT_FALSE(SameJobConfiguration(d / "job.toml", other));
  // A job.toml of a release before the compute keys (no [compute] table) is the same job.
  std::string old = c.ToToml();
  old.erase(old.find("[compute]"), old.find("[depth]") - old.find("[compute]"));
  WriteTextAtomically(d / "old.toml", old);
  EXPECT_TRUE(SameJobConfiguration(d / "old.toml", elsewhere));
  WriteTextAtomically(d / "broken.toml", "[optimise\n");
  EXPECT_FALSE(SameJobConfiguration(d / "broken.toml", c));
}

// initialise.dsm: relative to the TOML file in a file, to the working directory on the command line; stored
// absolute either way, so that job.toml names the same file from any directory.
TEST(JobConfig, RelativeDsmPathsAreResolvedAndStoredAbsolute) {
  const fs::path d = fs::temp_directory_path() / "satsplat_config_paths_test";
  fs::remove_all(d);
  fs::create_directories(d / "jobs");
  WriteTextAtomically(d / "jobs" / "job.toml", "[initialise]\ndsm = \"../init/dsm.tif\"\n");
  JobConfig file;
  file.LoadToml(d / "jobs" / "job.toml");
  EXPECT_EQ(fs::path(file.initialise.dsm), (d / "init" / "dsm.tif").lexically_normal());

  JobConfig line;
  line.Set("initialise.dsm=init/dsm.tif");
  EXPECT_EQ(fs::path(line.initialise.dsm), (fs::current_path() / "init" / "dsm.tif").lexically_normal());
  EXPECT_EQ(AbsolutePath("a/./b/../c.tif"), (fs::current_path() / "a" / "c.tif").lexically_normal().string());

  // An absolute path passes through; a set path survives a later file that does not name the key, and the
  // effective configuration read back from another folder names the same file.
  JobConfig both;
  both.Set("initialise.dsm=" + (d / "x.tif").string());
  WriteTextAtomically(d / "other.toml", "[optimise]\niterations = 10\n");
  both.LoadToml(d / "other.toml");
  EXPECT_EQ(both.initialise.dsm, (d / "x.tif").string());
  WriteTextAtomically(d / "jobs" / "effective.toml", file.ToToml());
  JobConfig back;
  back.LoadToml(d / "jobs" / "effective.toml");
  EXPECT_EQ(back.initialise.dsm, file.initialise.dsm);
}

}  // namespace
}  // namespace satsplat::jobs
