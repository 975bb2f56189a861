// `satsplat run` under mpiexec on a 9-tile plan of the tiny scene: ranks agree, a failing tile fails alone,
// a killed rank leaves nothing half-written, and --resume redoes only what is missing.

#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <functional>
#include <nlohmann/json.hpp>
#include <set>
#include <thread>

#include "io/model_store.h"
#include "io/raster.h"
#include "jobs/checkpoint.h"
#include "jobs/config.h"
#include "jobs/tile_job.h"
#include "synth_scene.h"
#include "test_util.h"
#include "tiling/plan.h"
#include "util/atomic_file.h"
#include "util/folder_lock.h"

namespace satsplat {
namespace {
namespace fs = std::filesystem;
using nlohmann::json;

struct Scene {
  fs::path dir, data, dsm, plan;
};

// The tiny scene and its plan (24 m tiles, 4 m overlap: 3 x 3 tiles), once per test process.
const Scene& TinyPlan() {
  static const Scene s = [] {
    const testing::SynthScene synthesized = testing::MakeSynthScene("mpi", "tiny", 1);
    Scene sc;
    sc.data = synthesized.dir;
    sc.dir = sc.data.parent_path();
    sc.dsm = synthesized.init_dsm;
    tiling::PlanOptions po;
    po.tile_size_m = 24;
    po.overlap_m = 4;
    po.dsm = sc.dsm;
    sc.plan = sc.dir / "plan.json";
    tiling::WritePlan(sc.plan, tiling::MakePlan(io::ReadDataset(sc.data), po));
    return sc;
  }();
  return s;
}

std::string Sets(const fs::path& dsm, int iterations) {
  return "--set initialise.dsm=" + dsm.string() + " --set optimise.iterations=" + std::to_string(iterations) +
         " --set refine.enabled=false --set export.renders=false";
}

std::string Mpiexec(int ranks) {
  return std::string("OMP_NUM_THREADS=1 ") + SATSPLAT_MPIEXEC +
         " --allow-run-as-root --oversubscribe -x OMP_NUM_THREADS -np " + std::to_string(ranks) + " ";
}

// Runs a shell command, output to <log>; returns the exit status.
int Shell(const std::string& cmd, const fs::path& log) {
  const int raw = std::system((cmd + " > " + log.string() + " 2>&1").c_str());
  return WIFEXITED(raw) ? WEXITSTATUS(raw) : -1;
}

int RunPlanWith(int ranks, const fs::path& out, const std::string& extra, int iterations = 5) {
  const Scene& s = TinyPlan();
  return Shell(Mpiexec(ranks) + SATSPLAT_EXE + " run " + s.plan.string() + " --out " + out.string() + " " +
                   Sets(s.dsm, iterations) + " " + extra,
               out.string() + ".log");
}

json Status(const fs::path& out) { return json::parse(ReadTextFile(out / "status.json")); }

const json& TileStatus(const json& status, const std::string& id) {
  for (const json& t : status["tiles"]) {
    if (t["id"] == id) return t;
  }
  throw std::runtime_error("no tile " + id);
}

std::string Log(const fs::path& out) { return ReadTextFile(out.string() + ".log"); }

fs::file_time_type MetricsTime(const fs::path& out, const std::string& id) {
  return fs::last_write_time(out / "tiles" / id / "metrics.json");
}

TEST(MpiRun, ThreeRanksGiveTheSameMosaicAsOne) {
  const fs::path dir = testing::FreshDir("mpi", "np_" + std::to_string(::getpid()));
  ASSERT_EQ(RunPlanWith(1, dir / "np1", ""), 0) << Log(dir / "np1");
  ASSERT_EQ(RunPlanWith(3, dir / "np3", ""), 0) << Log(dir / "np3");
  const io::Image a = io::RasterFile(dir / "np1/mosaic/dsm.tif").Read();
  const io::Image b = io::RasterFile(dir / "np3/mosaic/dsm.tif").Read();
  ASSERT_EQ(a.data.size(), b.data.size());
  EXPECT_EQ(std::memcmp(a.data.data(), b.data.data(), a.data.size() * sizeof(float)), 0);
  const io::StoredModel ga = io::ReadModelHdf5(dir / "np1/mosaic/gaussians.h5");
  const io::StoredModel gb = io::ReadModelHdf5(dir / "np3/mosaic/gaussians.h5");
  ASSERT_EQ(ga.surfels.size(), gb.surfels.size());
  EXPECT_TRUE(ga.surfels.means_in_tile == gb.surfels.means_in_tile);
  EXPECT_TRUE(ga.surfels.features == gb.surfels.features);
  // The dynamic queue spread the tiles over the ranks; every tile is done.
  const json st = Status(dir / "np3");
  EXPECT_EQ(st["counts"]["done"], 9);
  EXPECT_EQ(st["ranks"], 3);
  std::set<int> ranks;
  for (const json& t : st["tiles"]) ranks.insert(t["rank"].get<int>());
  EXPECT_GE(ranks.size(), 2u);
  // The mosaic covers the AOI.
  const json mj = json::parse(ReadTextFile(dir / "np3/mosaic/mosaic.json"));
  EXPECT_EQ(mj["tiles_used"], 9);
  EXPECT_EQ(mj["dsm"]["width"], 128);
  EXPECT_GT(mj["dsm"]["valid_cells"].get<int>(), 128 * 128 / 2);
}

// A regional run from the images alone: a plan without a DSM, every tile its own stereo DSM over its extent and a
// margin, and neighbouring tiles that agree where they overlap (no seams from missing overlap).
TEST(MpiRun, FromTheImagesAloneEveryTileMakesItsStereoDsmAndNeighboursAgree) {
  const Scene& s = TinyPlan();
  const fs::path dir = testing::FreshDir("mpi", "stereo_" + std::to_string(::getpid()));
  tiling::PlanOptions po;
  po.tile_size_m = 32;
  po.overlap_m = 8;
  const fs::path plan_path = dir / "plan.json";
  const tiling::Plan plan = tiling::MakePlan(io::ReadDataset(s.data), po);
  tiling::WritePlan(plan_path, plan);
  ASSERT_GE(plan.tiles.size(), 4u);
  for (const auto& t : plan.tiles) ASSERT_TRUE(t.Runnable()) << t.id << ": " << t.flags.front();
  const fs::path out = dir / "run";
  ASSERT_EQ(Shell(Mpiexec(2) + SATSPLAT_EXE + " run " + plan_path.string() + " --out " + out.string() +
                      " --set optimise.iterations=5 --set export.renders=false --set refine.enabled=false",
                  out.string() + ".log"),
            0)
      << Log(out);
  const json st = Status(out);
  EXPECT_EQ(st["counts"]["done"].get<std::size_t>(), plan.tiles.size());
  // Each tile's stereo DSM covers its extent; where two neighbours overlap, their stereo DSMs agree.
  for (const auto& t : plan.tiles) EXPECT_TRUE(fs::exists(out / "tiles" / t.id / "stereo" / "dsm.tif")) << t.id;
  const auto& a = plan.tiles[0];
  const auto& b = plan.tiles[1];  // its eastern neighbour
  io::RasterFile fa(out / "tiles" / a.id / "stereo" / "dsm.tif");
  io::RasterFile fb(out / "tiles" / b.id / "stereo" / "dsm.tif");
  const auto ga = fa.georeference()->geotransform, gb = fb.georeference()->geotransform;
  const io::Image ia = fa.Read(), ib = fb.Read();
  std::vector<double> diffs;
  for (double e = b.extent.e0 + 0.25; e < a.extent.e1; e += 0.5)
    for (double n = a.extent.n0 + 0.25; n < a.extent.n1; n += 0.5) {
      const int ca = int((e - ga[0]) / ga[1]), ra = int((n - ga[3]) / ga[5]);
      const int cb = int((e - gb[0]) / gb[1]), rb = int((n - gb[3]) / gb[5]);
      const float va = ia.at(0, ra, ca), vb = ib.at(0, rb, cb);
      if (va > -9000 && vb > -9000) diffs.push_back(std::abs(double(va) - double(vb)));
    }
  ASSERT_GT(diffs.size(), 100u);
  std::nth_element(diffs.begin(), diffs.begin() + std::ptrdiff_t(diffs.size() / 2), diffs.end());
  EXPECT_LT(diffs[diffs.size() / 2], 0.3)
      << "median height difference in the overlap of " << a.id << " and " << b.id;
  // The mosaic covers the AOI.
  const json mj = json::parse(ReadTextFile(out / "mosaic/mosaic.json"));
  EXPECT_EQ(mj["tiles_used"].get<std::size_t>(), plan.tiles.size());
  EXPECT_GT(mj["dsm"]["valid_cells"].get<double>(),
            0.9 * mj["dsm"]["width"].get<double>() * mj["dsm"]["height"].get<double>());
}

TEST(MpiRun, ACorruptTileFailsAloneAndResumeRedoesOnlyItAndATruncatedModelIsRedone) {
  const Scene& s = TinyPlan();
  const fs::path dir = testing::FreshDir("mpi", "corrupt_" + std::to_string(::getpid()));
  // The init DSM with the centre tile's whole extent blanked: that tile has no valid heights.
  const fs::path dsm = dir / "dsm.tif";
  io::RasterFile good(s.dsm);
  const io::Image heights = good.Read({1});
  io::Image blank = heights;
  const tiling::Plan plan = tiling::ReadPlan(s.plan);
  const tiling::Tile& centre = plan.Find("r001_c001");
  const auto gt = good.georeference()->geotransform;
  for (int r = 0; r < blank.height; ++r)
    for (int c = 0; c < blank.width; ++c) {
      const double e = gt[0] + (c + 0.5) * gt[1], n = gt[3] + (r + 0.5) * gt[5];
      if (centre.extent.Contains(e, n)) blank.at(0, r, c) = -9999.0f;
    }
  io::GeoTiffOptions go;
  go.nodata = -9999.0;
  go.georeference = good.georeference();
  io::WriteGeoTiff(dsm, blank, go);

  const fs::path out = dir / "run";
  const std::string cmd =
      Mpiexec(2) + SATSPLAT_EXE + " run " + s.plan.string() + " --out " + out.string() + " " + Sets(dsm, 5);
  EXPECT_NE(Shell(cmd, dir / "first.log"), 0);
  const std::string first = ReadTextFile(dir / "first.log");
  EXPECT_NE(first.find("1 of 9 tiles failed"), std::string::npos) << first;
  json st = Status(out);
  EXPECT_EQ(st["counts"]["done"], 8);
  EXPECT_EQ(st["counts"]["failed"], 1);
  const json& failed = TileStatus(st, "r001_c001");
  EXPECT_EQ(failed["state"], "failed");
  EXPECT_NE(failed["message"].get<std::string>().find("holds no valid heights"), std::string::npos) << failed;
  // The mosaic of the others exists.
  EXPECT_TRUE(fs::exists(out / "mosaic/dsm.tif"));
  const auto before = MetricsTime(out, "r000_c000");

  // Fix the input; --resume reruns only the failed tile.
  io::WriteGeoTiff(dsm, heights, go);
  ASSERT_EQ(Shell(cmd + " --resume", dir / "second.log"), 0) << ReadTextFile(dir / "second.log");
  st = Status(out);
  EXPECT_EQ(st["counts"]["done"], 9);
  int reused = 0;
  for (const json& t : st["tiles"]) reused += t.value("reused", false) ? 1 : 0;
  EXPECT_EQ(reused, 8);
  EXPECT_FALSE(TileStatus(st, "r001_c001").value("reused", false));
  EXPECT_EQ(MetricsTime(out, "r000_c000"), before);
  EXPECT_TRUE(fs::exists(out / "tiles/r001_c001/metrics.json"));

  // A finished tile's model.h5 cut to half its size: --resume redoes that tile (its stages do not count as
  // complete over an output that does not read back), marks it done, and the mosaic has every tile again.
  const fs::path model = out / "tiles/r000_c000/model.h5";
  fs::resize_file(model, fs::file_size(model) / 2);
  ASSERT_EQ(Shell(cmd + " --resume", dir / "third.log"), 0) << ReadTextFile(dir / "third.log");
  const std::string third = ReadTextFile(dir / "third.log");
  EXPECT_NE(third.find("tile r000_c000: to redo"), std::string::npos) << third;
  EXPECT_EQ(third.find("left out"), std::string::npos) << third;
  st = Status(out);
  EXPECT_EQ(st["counts"]["done"], 9);
  EXPECT_FALSE(TileStatus(st, "r000_c000").value("reused", false));
  EXPECT_NO_THROW(io::ReadModelHdf5(model));
  EXPECT_NE(MetricsTime(out, "r000_c000"), before);
}

// Every file under a final name in the tile folders reads back (atomic writes): nothing half-written.
void ExpectNothingHalfWritten(const fs::path& out, const jobs::JobConfig& config) {
  for (const auto& tile : fs::directory_iterator(out / "tiles")) {
    if (fs::exists(tile.path() / "metrics.json")) {
      std::string why;
      EXPECT_TRUE(jobs::TileOutputsValid(tile.path(), config, &why)) << tile.path() << ": " << why;
    }
    for (const auto& f : fs::recursive_directory_iterator(tile.path())) {
      const std::string name = f.path().filename().string();
      if (!f.is_regular_file() || name.rfind(".tmp-", 0) == 0) continue;
      const std::string ext = f.path().extension().string();
      try {
        if (ext == ".json") {
          EXPECT_FALSE(json::parse(ReadTextFile(f.path())).is_discarded());
        }
        if (ext == ".tif") io::RasterFile(f.path()).CheckReadable();
        if (name == "model.h5") io::ReadModelHdf5(f.path());
        if (name == "checkpoint.h5") jobs::ReadCheckpoint(f.path());
      } catch (const std::exception& e) {
        ADD_FAILURE() << "half-written " << f.path() << ": " << e.what();
      }
    }
  }
}

// The satsplat processes (ranks) whose command line names `out`.
std::vector<pid_t> RankPids(const fs::path& out) {
  std::vector<pid_t> pids;
  for (const auto& p : fs::directory_iterator("/proc")) {
    const std::string name = p.path().filename().string();
    if (name.find_first_not_of("0123456789") != std::string::npos) continue;
    std::error_code ec;
    const fs::path exe = fs::read_symlink(p.path() / "exe", ec);
    if (ec || exe.filename() != "satsplat") continue;
    std::ifstream in(p.path() / "cmdline");
    std::string cmdline((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    if (cmdline.find(out.string()) != std::string::npos) pids.push_back(pid_t(std::stoi(name)));
  }
  return pids;
}

// Starts `cmd` through /bin/sh in a process group of its own (so the test can signal every rank), its output in
// `log`; the child's pid, or -1 when fork fails.
pid_t StartInOwnProcessGroup(const std::string& cmd, const fs::path& log) {
  const pid_t child = fork();
  if (child == 0) {
    setpgid(0, 0);
    execl("/bin/sh", "sh", "-c", (cmd + " > " + log.string() + " 2>&1").c_str(), nullptr);
    _exit(127);
  }
  return child;
}

// Reads the run's status.json every `every` until `act` (given each status that parses) returns true: true then,
// false after 240 s.
bool PollStatus(const fs::path& out, std::chrono::milliseconds every,
                const std::function<bool(const json&)>& act) {
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(240);
  while (std::chrono::steady_clock::now() < deadline) {
    std::this_thread::sleep_for(every);
    json st;
    try {
      st = Status(out);
    } catch (const std::exception&) {
      continue;
    }
    if (act(st)) return true;
  }
  return false;
}

TEST(MpiRun, AKilledRankThenResumeCompletesWithoutRedoingFinishedTiles) {
  const Scene& s = TinyPlan();
  const fs::path dir = testing::FreshDir("mpi", "kill_" + std::to_string(::getpid()));
  const fs::path out = dir / "run";
  const int iterations = 40;  // long enough tiles to kill a rank inside one
  const std::string cmd = Mpiexec(2) + SATSPLAT_EXE + " run " + s.plan.string() + " --out " + out.string() + " " +
                          Sets(s.dsm, iterations);
  const pid_t child = StartInOwnProcessGroup(cmd, dir / "first.log");
  ASSERT_GE(child, 0);
  // Wait until two tiles are done and others are running, then kill a rank.
  const bool killed = PollStatus(out, std::chrono::milliseconds(200), [&](const json& st) {
    if (st["counts"]["done"].get<int>() < 2 || st["counts"]["running"].get<int>() < 1) return false;
    const auto pids = RankPids(out);
    if (pids.empty()) return false;
    ::kill(*std::max_element(pids.begin(), pids.end()), SIGKILL);
    return true;
  });
  ASSERT_TRUE(killed) << ReadTextFile(dir / "first.log");
  int raw = 0;
  const auto wait_deadline = std::chrono::steady_clock::now() + std::chrono::seconds(120);
  while (waitpid(child, &raw, WNOHANG) == 0) {
    if (std::chrono::steady_clock::now() > wait_deadline) {
      ::kill(-child, SIGKILL);
      waitpid(child, &raw, 0);
      FAIL() << "mpiexec did not end after a rank was killed";
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
  EXPECT_FALSE(WIFEXITED(raw) && WEXITSTATUS(raw) == 0) << "the killed run reported success";
  for (pid_t p : RankPids(out)) ::kill(p, SIGKILL);  // no rank outlives the run

  jobs::JobConfig config;
  config.Set("initialise.dsm=\"" + s.dsm.string() + "\"");
  config.Set("optimise.iterations=" + std::to_string(iterations));
  config.Set("refine.enabled=false");
  config.Set("export.renders=false");
  ExpectNothingHalfWritten(out, config);
  const json killed_status = Status(out);
  std::map<std::string, fs::file_time_type> finished;
  for (const json& t : killed_status["tiles"]) {
    if (t["state"] == "done") finished[t["id"]] = MetricsTime(out, t["id"]);
  }
  ASSERT_GE(finished.size(), 2u);
  ASSERT_LT(finished.size(), 9u);

  ASSERT_EQ(Shell(cmd + " --resume", dir / "second.log"), 0) << ReadTextFile(dir / "second.log");
  const json st = Status(out);
  EXPECT_EQ(st["counts"]["done"], 9);
  for (const auto& [id, time] : finished) {
    EXPECT_TRUE(TileStatus(st, id).value("reused", false)) << id;
    EXPECT_EQ(MetricsTime(out, id), time) << id << " was redone";
  }
  EXPECT_TRUE(fs::exists(out / "mosaic/dsm.tif"));
  ExpectNothingHalfWritten(out, config);
}

// SIGTERM to every rank (as srun passes on Slurm's time-limit signal) while tiles run: each running tile writes
// its checkpoint at the step it reached and is recorded "interrupted", not failed; no tile starts after it; the
// run exits 75 (kExitInterrupted); --resume continues the interrupted tiles from their checkpoints' iterations.
TEST(MpiRun, SigtermInterruptsTheRunningTilesAndResumeContinuesThem) {
  const Scene& s = TinyPlan();
  const fs::path dir = testing::FreshDir("mpi", "term_" + std::to_string(::getpid()));
  const fs::path out = dir / "run";
  const int iterations = 60;
  const std::string cmd = Mpiexec(2) + SATSPLAT_EXE + " run " + s.plan.string() + " --out " + out.string() + " " +
                          Sets(s.dsm, iterations);
  const pid_t child = StartInOwnProcessGroup(cmd, dir / "first.log");
  ASSERT_GE(child, 0);
  const bool signalled = PollStatus(out, std::chrono::milliseconds(50), [&](const json& st) {
    // Signal just after a tile started (the status written at its start, less than a second ago): a tile
    // found running in an older status may be past its last stage by the time the signal lands, and a tile
    // that is past its last stage rightly finishes as done.
    const double written_s = st.value("elapsed_s", 0.0);
    const bool fresh = fs::file_time_type::clock::now() - fs::last_write_time(out / "status.json") <
                       std::chrono::milliseconds(1000);
    bool just_started = false;
    for (const json& t : st["tiles"]) {
      if (t["state"] == "running" && written_s - t.value("started_s", 0.0) < 0.2) just_started = true;
    }
    if (st["counts"]["done"].get<int>() < 1 || !just_started || !fresh) return false;
    const auto pids = RankPids(out);
    if (pids.size() < 2) return false;
    for (pid_t p : pids) ::kill(p, SIGTERM);
    return true;
  });
  ASSERT_TRUE(signalled) << ReadTextFile(dir / "first.log");
  int raw = 0;
  ASSERT_EQ(waitpid(child, &raw, 0), child);
  const std::string first = ReadTextFile(dir / "first.log");
  ASSERT_TRUE(WIFEXITED(raw)) << first;
  EXPECT_EQ(WEXITSTATUS(raw), 75) << first;
  const json st = Status(out);
  EXPECT_EQ(st["counts"]["failed"], 0) << st.dump(2);
  EXPECT_GE(st["counts"]["interrupted"].get<int>(), 1) << st.dump(2);
  EXPECT_EQ(st["counts"]["running"], 0) << st.dump(2);
  EXPECT_LT(st["counts"]["done"].get<int>(), 9) << st.dump(2);
  EXPECT_FALSE(fs::exists(out / "mosaic" / "dsm.tif"));
  std::vector<int> resume_at;  // the interrupted tiles' checkpoint iterations
  for (const json& t : st["tiles"]) {
    if (t["state"] != "interrupted") continue;
    EXPECT_NE(t.value("message", "").find("SIGTERM"), std::string::npos) << t.dump();
    const fs::path ck = out / "tiles" / t["id"].get<std::string>() / "optimise" / "checkpoint.h5";
    if (fs::exists(ck)) resume_at.push_back(jobs::ReadCheckpoint(ck).iteration);
  }
  jobs::JobConfig config;
  config.Set("initialise.dsm=\"" + s.dsm.string() + "\"");
  config.Set("optimise.iterations=" + std::to_string(iterations));
  config.Set("refine.enabled=false");
  config.Set("export.renders=false");
  ExpectNothingHalfWritten(out, config);

  ASSERT_EQ(Shell(cmd + " --resume", dir / "second.log"), 0) << ReadTextFile(dir / "second.log");
  const std::string second = ReadTextFile(dir / "second.log");
  EXPECT_EQ(Status(out)["counts"]["done"], 9);
  for (int it : resume_at) {
    EXPECT_GT(it, 0);
    EXPECT_NE(second.find("resuming at iteration " + std::to_string(it) + " "), std::string::npos) << second;
  }
  EXPECT_TRUE(fs::exists(out / "mosaic/dsm.tif"));
}

// One run per folder: while another process holds the run folder's lock, `run` is refused naming its pid.
TEST(RunCli, ASecondRunOnTheSameFolderIsRefusedNamingTheHolder) {
  const Scene& s = TinyPlan();
  const fs::path dir = testing::FreshDir("mpi", "lock_" + std::to_string(::getpid()));
  const fs::path out = dir / "run";
  const FolderLock held(out);
  EXPECT_EQ(Shell(std::string(SATSPLAT_EXE) + " run " + s.plan.string() + " --out " + out.string() + " " +
                      Sets(s.dsm, 2),
                  dir / "a.log"),
            1);
  const std::string a = ReadTextFile(dir / "a.log");
  EXPECT_NE(a.find("another satsplat process is writing here"), std::string::npos) << a;
  EXPECT_NE(a.find("pid " + std::to_string(::getpid())), std::string::npos) << a;
  EXPECT_FALSE(fs::exists(out / "status.json"));
}

TEST(RunCli, RefusesAFolderHoldingARunWithoutResumeAndAnotherConfigWithIt) {
  const Scene& s = TinyPlan();
  const fs::path dir = testing::FreshDir("mpi", "cli_" + std::to_string(::getpid()));
  const fs::path out = dir / "run";
  const std::string base = std::string(SATSPLAT_EXE) + " run " + s.plan.string() + " --out " + out.string() + " ";
  fs::create_directories(out);
  WriteTextAtomically(out / "status.json", "{}");
  EXPECT_EQ(Shell(base + Sets(s.dsm, 5), dir / "a.log"), 1);
  const std::string a = ReadTextFile(dir / "a.log");
  EXPECT_NE(a.find("holds a run already (status.json); pass --resume"), std::string::npos) << a;
  WriteTextAtomically(out / "job.toml", "# another configuration\n");
  EXPECT_EQ(Shell(base + Sets(s.dsm, 5) + " --resume", dir / "b.log"), 1);
  EXPECT_NE(ReadTextFile(dir / "b.log").find("another configuration"), std::string::npos);
  // Not a plan; not a run folder; a bad --aoi.
  EXPECT_EQ(Shell(std::string(SATSPLAT_EXE) + " run " + s.dsm.string() + " --out " + (dir / "x").string(),
                  dir / "c.log"),
            1);
  EXPECT_NE(ReadTextFile(dir / "c.log").find("is not valid JSON"), std::string::npos)
      << ReadTextFile(dir / "c.log");
  EXPECT_EQ(Shell(std::string(SATSPLAT_EXE) + " mosaic " + dir.string(), dir / "d.log"), 1);
  EXPECT_NE(ReadTextFile(dir / "d.log").find("is not a run folder"), std::string::npos);
  EXPECT_EQ(Shell(std::string(SATSPLAT_EXE) + " plan " + s.data.string() + " --out " + (dir / "p.json").string() +
                      " --aoi 1,2,x,4",
                  dir / "e.log"),
            1);
  EXPECT_NE(ReadTextFile(dir / "e.log").find("--aoi '1,2,x,4': 'x' is not a number"), std::string::npos);
  EXPECT_FALSE(fs::exists(dir / "p.json"));
  // A plan whose every tile is flagged: nothing can run, and the run says so with a non-zero status.
  tiling::PlanOptions strict;
  strict.tile_size_m = 32;
  strict.overlap_m = 4;
  strict.dsm = s.dsm;
  strict.max_affine_residual_px = 1e-9;
  tiling::WritePlan(dir / "flagged.json", tiling::MakePlan(io::ReadDataset(s.data), strict));
  EXPECT_EQ(Shell(std::string(SATSPLAT_EXE) + " run " + (dir / "flagged.json").string() + " --out " +
                      (dir / "flagged").string() + " " + Sets(s.dsm, 5),
                  dir / "f.log"),
            1);
  const std::string f = ReadTextFile(dir / "f.log");
  EXPECT_NE(f.find("no tile could run: all 4 tiles are flagged by the plan"), std::string::npos) << f;
  EXPECT_EQ(Status(dir / "flagged")["counts"]["skipped"], 4);
}

}  // namespace
}  // namespace satsplat
