#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <regex>
#include <thread>

#include "cli_helpers.h"
#include "io/model_store.h"
#include "util/folder_lock.h"

namespace satsplat::testing {
namespace {
namespace fs = std::filesystem;

const fs::path& Scene() {
  static const fs::path dir = [] {
    const fs::path d = fs::temp_directory_path() / ("satsplat_cli_rec_scene_" + std::to_string(::getpid()));
    fs::remove_all(d);
    const CommandResult r = RunSatsplat("--log-level warn synth --preset tiny --seed 5 --out " + d.string());
    EXPECT_EQ(r.status, 0) << r.err;
    return d;
  }();
  return dir;
}

TEST(ReconstructCli, RunsTheTileJobWithSetOverrides) {
  const fs::path out = fs::temp_directory_path() / ("satsplat_cli_rec_out_" + std::to_string(::getpid()));
  fs::remove_all(out);
  const CommandResult r = RunSatsplat(
      "reconstruct " + Scene().string() + " --out " + out.string() + " --init-dsm " +
      (Scene() / "init" / "SYN_005_DSM_init.tif").string() +
      " --set optimise.iterations=4 --set refine.enabled=false --set export.renders=false --set job.log_every=2");
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_NE(r.out.find("MAE_reg"), std::string::npos) << r.out;
  EXPECT_NE(r.err.find("optimise      4/4"), std::string::npos) << r.err;  // plain progress lines off a terminal
  const auto m = nlohmann::json::parse(ReadTextFile(out / "metrics.json"));
  EXPECT_EQ(m["iterations"], 4);
  EXPECT_TRUE(fs::exists(out / "dsm.tif"));
  EXPECT_NE(ReadTextFile(out / "job.toml").find("iterations = 4"), std::string::npos);
  // The report, written at the end, and its path printed.
  EXPECT_NE(r.out.find("reconstruct: report " + (out / "report" / "index.html").string()), std::string::npos)
      << r.out;
  EXPECT_TRUE(fs::exists(out / "report" / "index.html"));
}

TEST(ReconstructCli, BadConfigurationIsOneLineAndExitOne) {
  const fs::path out = fs::temp_directory_path() / ("satsplat_cli_rec_bad_" + std::to_string(::getpid()));
  fs::remove_all(out);
  const CommandResult r =
      RunSatsplat("reconstruct " + Scene().string() + " --out " + out.string() + " --set optimise.iterashuns=3");
  EXPECT_EQ(r.status, 1);
  EXPECT_NE(r.err.find("unknown configuration key 'optimise.iterashuns'"), std::string::npos) << r.err;
  EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;
  const CommandResult h = RunSatsplat("reconstruct --help-config");
  EXPECT_EQ(h.status, 0);
  EXPECT_NE(h.out.find("optimise.iterations = 12000"), std::string::npos);
  EXPECT_NE(h.out.find("optimise.weights.shadow = 0.01"), std::string::npos);
}

// The iteration N of the first "<prefix> N" in `log`, -1 when none.
int IterationAfter(const std::string& log, const std::string& prefix) {
  std::smatch m;
  if (!std::regex_search(log, m, std::regex(prefix + " ([0-9]+)"))) return -1;
  return std::stoi(m[1]);
}

// SIGTERM while reconstruct optimises (as Slurm sends at the time limit, after the first checkpoint): exit status
// 75 (kExitInterrupted) with a checkpoint at the iteration reached, then the same command resumes from that
// iteration and ends bit for bit as an uninterrupted run (the interrupt falls after the densification window,
// where every resume is exact).
TEST(ReconstructCli, SigtermCheckpointsExitsSeventyFiveAndTheRerunResumesToTheSameModel) {
  const std::string tag = std::to_string(::getpid());
  const fs::path full = fs::temp_directory_path() / ("satsplat_cli_rec_sig_full_" + tag);
  const fs::path part = fs::temp_directory_path() / ("satsplat_cli_rec_sig_part_" + tag);
  fs::remove_all(full);
  fs::remove_all(part);
  const std::string args = "reconstruct " + Scene().string() + " --init-dsm " +
                           (Scene() / "init" / "SYN_005_DSM_init.tif").string() +
                           " --set optimise.iterations=120 --set job.checkpoint_every=20"
                           " --set optimise.densification.every=20 --set optimise.densification.start=20"
                           " --set optimise.densification.stop=20 --set refine.enabled=false"
                           " --set export.renders=false --out ";
  ASSERT_EQ(RunSatsplat(args + full.string()).status, 0);

  const fs::path log = fs::temp_directory_path() / ("satsplat_cli_rec_sig_" + tag + ".log");
  const pid_t child = ::fork();
  ASSERT_GE(child, 0);
  if (child == 0) {
    const std::string cmd =
        std::string("exec ") + SATSPLAT_EXE + " " + args + part.string() + " > " + log.string() + " 2>&1";
    ::execl("/bin/sh", "sh", "-c", cmd.c_str(), nullptr);
    ::_exit(127);
  }
  // The first checkpoint (iteration 20) appears, then the signal.
  const fs::path checkpoint = part / "optimise" / "checkpoint.h5";
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(300);
  while (!fs::exists(checkpoint) && std::chrono::steady_clock::now() < deadline) {
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  ASSERT_TRUE(fs::exists(checkpoint)) << ReadTextFile(log);
  ::kill(child, SIGTERM);
  int raw = 0;
  ASSERT_EQ(::waitpid(child, &raw, 0), child);
  const std::string first = ReadTextFile(log);
  ASSERT_TRUE(WIFEXITED(raw)) << first;
  EXPECT_EQ(WEXITSTATUS(raw), 75) << first;
  EXPECT_NE(first.find("interrupted"), std::string::npos) << first;
  EXPECT_FALSE(fs::exists(part / "metrics.json"));
  const int stopped_at = IterationAfter(first, "optimise: SIGTERM at iteration");
  EXPECT_GE(stopped_at, 20) << first;  // 20 when the signal came while the first checkpoint was read back
  EXPECT_LT(stopped_at, 120) << first;

  const CommandResult second = RunSatsplat(args + part.string());
  ASSERT_EQ(second.status, 0) << second.err;
  EXPECT_EQ(IterationAfter(second.err, "optimise: resuming at iteration"), stopped_at) << second.err;
  const io::StoredModel a = io::ReadModelHdf5(full / "model.h5");
  const io::StoredModel b = io::ReadModelHdf5(part / "model.h5");
  ASSERT_EQ(a.surfels.size(), b.surfels.size());
  EXPECT_TRUE(a.surfels.means_in_tile == b.surfels.means_in_tile);
  EXPECT_TRUE(a.surfels.opacity_logits == b.surfels.opacity_logits);
}

// One job per folder: while another process holds OUT's lock, reconstruct is refused naming the holder's pid and
// writes nothing there.
TEST(ReconstructCli, ASecondProcessOnTheSameFolderIsRefusedNamingTheHolder) {
  const fs::path out = fs::temp_directory_path() / ("satsplat_cli_rec_lock_" + std::to_string(::getpid()));
  fs::remove_all(out);
  const FolderLock held(out);
  const CommandResult r = RunSatsplat("reconstruct " + Scene().string() + " --out " + out.string() +
                                      " --init-dsm " + (Scene() / "init" / "SYN_005_DSM_init.tif").string() +
                                      " --set optimise.iterations=2 --set refine.enabled=false");
  EXPECT_EQ(r.status, 1) << r.err;
  EXPECT_NE(r.err.find("another satsplat process is writing here"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("pid " + std::to_string(::getpid())), std::string::npos) << r.err;
  EXPECT_FALSE(fs::exists(out / "job.toml"));
}

// `satsplat --help` names the exit statuses, the interrupted one included.
TEST(ReconstructCli, HelpListsTheExitStatuses) {
  const CommandResult h = RunSatsplat("--help");
  EXPECT_EQ(h.status, 0);
  EXPECT_NE(h.out.find("75 interrupted by SIGTERM"), std::string::npos) << h.out;
}

}  // namespace
}  // namespace satsplat::testing
