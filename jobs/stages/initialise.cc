// The initialise stage (paper, "Photogrammetric initialization"): surfels from the initial DSM by area-weighted
// sampling (holes filled from their rims, ground candidates under steep raised cells), albedo from the images,
// identity radiometry; and the initial model's DSM.

#include <spdlog/spdlog.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <optional>

#include "io/model_store.h"
#include "jobs/model_dsm.h"
#include "jobs/stages/registry.h"
#include "photogrammetry/dsm_to_surfels.h"
#include "util/error.h"

namespace satsplat::jobs {
namespace fs = std::filesystem;

namespace {

class InitialiseStage : public Stage {
 public:
  std::string name() const override { return "initialise"; }
  StageIo io(const JobContext&) const override {
    StageIo io;
    io.outputs = {"initialise/model.h5", "initialise/dsm.tif", "initialise/dsm_mask.tif"};
    io.model = "initialise/model.h5";
    io.dsm = "initialise/dsm.tif";
    return io;
  }
  std::vector<std::string> option_keys() const override {
    return {"initialise.", "job.seed", "export.dsm_gsd_m", "export.fill_holes"};
  }
  StageStatus Run(JobContext& ctx) override {
    const JobConfig& cfg = ctx.options.config;
    std::optional<Eigen::AlignedBox2d> box;
    if (ctx.options.tile_utm)
      box = Eigen::AlignedBox2d(Eigen::Vector2d(ctx.x0, ctx.y0), Eigen::Vector2d(ctx.x1, ctx.y1));
    photogrammetry::DsmGrid grid = photogrammetry::ReadDsmInTileFrame(ctx.init_dsm, *ctx.frame, box);
    if (cfg.initialise.fill_holes) {
      const int filled = photogrammetry::FillDsmHoles(&grid);
      spdlog::info("initialise: filled {} of {} DSM cells ({:.1f} %) from the holes' rims", filled,
                   grid.dsm.width * grid.dsm.height, 100.0 * filled / double(grid.dsm.width * grid.dsm.height));
    }
    photogrammetry::DsmToSurfelsOptions o;
    o.seed = cfg.job.seed;
    o.samples_per_flat_cell = cfg.initialise.samples_per_flat_cell;
    o.max_samples_per_cell = cfg.initialise.max_samples_per_cell;
    o.scale_per_spacing = cfg.initialise.scale_per_spacing;
    optim::SceneModel m;
    m.surfels = photogrammetry::DsmToSurfels(grid, o);
    SATSPLAT_CHECK(m.surfels.size() > 0, "the initial DSM gave no surfels");
    if (cfg.initialise.ground_candidates) {
      photogrammetry::GroundCandidateOptions go;
      go.window_m = cfg.initialise.ground_window_m;
      go.opacity = cfg.initialise.ground_candidate_opacity;
      go.min_slope_deg = cfg.initialise.ground_candidate_min_slope_deg;
      go.scale_per_spacing = cfg.initialise.scale_per_spacing;
      const auto candidates = photogrammetry::GroundCandidates(grid, go);
      // The DSM's surfels over the candidates start fainter than them (initialise.ground_upper_opacity), so that
      // the images can reveal the ground where they see it and restore the DSM's surface where they see that.
      const float upper =
          float(std::log(cfg.initialise.ground_upper_opacity / (1 - cfg.initialise.ground_upper_opacity)));
      int lowered = 0;
      for (int i = 0; i < m.surfels.size(); ++i) {
        const long cell =
            photogrammetry::CellIndexAt(grid, m.surfels.means_in_tile(i, 0), m.surfels.means_in_tile(i, 1));
        if (cell >= 0 && candidates.cells[std::size_t(cell)]) m.surfels.opacity_logits(i) = upper, ++lowered;
      }
      spdlog::info("initialise: {} ground candidates under steep raised DSM cells ({} DSM surfels above them)",
                   candidates.surfels.size(), lowered);
      optim::AppendSurfels(candidates.surfels, &m.surfels);
    }
    // Albedo from the images: the median of each surfel centre's colour over the views that see it inside.
    const int n = m.surfels.size();
#pragma omp parallel for schedule(static)
    for (int i = 0; i < n; ++i) {
      const Eigen::Vector3d p = m.surfels.means_in_tile.row(i).cast<double>().transpose();
      std::vector<float> samples[3];
      for (const auto& v : ctx.views) {
        const Eigen::Vector2d x = v.camera.W * p + v.camera.b;
        const int c = int(std::lround(x.x())), r = int(std::lround(x.y()));
        if (c < 0 || r < 0 || c >= v.camera.width || r >= v.camera.height) continue;
        for (int ch = 0; ch < 3; ++ch) samples[ch].push_back(v.target.at(ch, r, c));
      }
      for (int ch = 0; ch < 3 && !samples[ch].empty(); ++ch) {
        auto mid = samples[ch].begin() + std::ptrdiff_t(samples[ch].size() / 2);
        std::nth_element(samples[ch].begin(), mid, samples[ch].end());
        m.surfels.features(i, ch) = *mid;
      }
    }
    m.radiometry.resize(ctx.views.size());
    m.camera_offsets_px.assign(ctx.views.size(), Eigen::Vector2d::Zero());
    fs::create_directories(ctx.Out("initialise"));
    io::WriteModelHdf5(ctx.Out("initialise/model.h5"), ctx.ToStored(m));
    // The initial model's DSM, the "before" of the export's scores (filled like the export's).
    const ModelDsmStats dsm = WriteModelDsm(ctx, m, ctx.Out("initialise/dsm.tif"));
    spdlog::info("initialise: the model's DSM measured on {:.1f} % of its cells, {} filled",
                 100 * dsm.measured_fraction(), dsm.filled);
    spdlog::info("initialise: {} surfels from {}", n, ctx.init_dsm.string());
    return StageStatus::kDone;
  }
};

}  // namespace

std::unique_ptr<Stage> MakeInitialiseStage() { return std::make_unique<InitialiseStage>(); }

}  // namespace satsplat::jobs
