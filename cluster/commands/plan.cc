// satsplat plan DATASET --out plan.json [--tile-size M] [--overlap M] [--aoi E0,N0,E1,N1] [--dsm DSM.tif] ...

#include "tiling/plan.h"

#include <fmt/format.h>

#include <CLI/CLI.hpp>
#include <iostream>
#include <memory>

#include "commands/commands.h"
#include "commands/parse.h"
#include "io/dataset.h"
#include "util/error.h"

namespace satsplat::cli {

void RegisterPlanCommand(CLI::App& app) {
  CLI::App* cmd = app.add_subcommand("plan", "Cut the area of interest into overlapping tiles for `satsplat run`");
  struct Args {
    std::string dataset, out, aoi, heights, dsm;
    tiling::PlanOptions options;
    int epsg = 0;
  };
  auto a = std::make_shared<Args>();
  cmd->add_option("DATASET", a->dataset, "Dataset folder (DFC2019, Sat-NeRF or GeoTIFF+RPC)")->required();
  cmd->add_option("--out", a->out, "Plan file to write (JSON)")->required();
  cmd->add_option("--tile-size", a->options.tile_size_m, "Tile size, metres")
      ->default_val(tiling::kDefaultTileSizeM);
  cmd->add_option("--overlap", a->options.overlap_m, "Overlap of neighbouring tiles, metres")
      ->default_val(tiling::kDefaultOverlapM);
  cmd->add_option("--aoi", a->aoi,
                  "Area E0,N0,E1,N1 in UTM metres (default: the DSM's extent, else the largest "
                  "area on the grid that --min-images images see at every height)");
  cmd->add_option("--dsm", a->dsm, "Initial DSM (UTM GeoTIFF): default AOI, heights and zone");
  cmd->add_option("--heights", a->heights,
                  "Ellipsoidal height range LO,HI, metres (default: the DSM's, else the "
                  "images' metadata)");
  cmd->add_option("--epsg", a->epsg, "UTM zone as EPSG code (default: the DSM's, else the images' centre)");
  cmd->add_option("--min-images", a->options.min_images, "Images a tile needs")
      ->default_val(tiling::kDefaultMinImages);
  cmd->add_option("--max-residual-px", a->options.max_affine_residual_px,
                  "Largest affine residual over a tile, pixels")
      ->default_val(tiling::kDefaultMaxAffineResidualPx);
  cmd->callback([a] {
    tiling::PlanOptions o = a->options;
    if (!a->aoi.empty()) {
      const auto v = ParseNumbers(a->aoi, 4, "--aoi");
      o.aoi = tiling::UtmBox{v[0], v[1], v[2], v[3]};
    }
    if (!a->heights.empty()) {
      const auto v = ParseNumbers(a->heights, 2, "--heights");
      o.heights = std::make_pair(v[0], v[1]);
    }
    if (a->epsg != 0) o.epsg = a->epsg;
    o.dsm = a->dsm;
    o.Check();
    const io::Dataset ds = io::ReadDataset(a->dataset);
    const tiling::Plan plan = tiling::MakePlan(ds, o);
    tiling::WritePlan(a->out, plan);
    int runnable = 0;
    std::size_t min_images = ds.images.size(), max_images = 0;
    double worst = 0;
    for (const auto& t : plan.tiles) {
      runnable += t.Runnable() ? 1 : 0;
      min_images = std::min(min_images, t.images.size());
      max_images = std::max(max_images, t.images.size());
      for (const auto& im : t.images) worst = std::max(worst, im.affine_max_px);
    }
    std::cout << fmt::format(
        "plan: {} tiles ({} x {}) of {} m with {} m overlap over E {:.1f}..{:.1f}, N {:.1f}..{:.1f} (EPSG:{}), "
        "heights {:.1f}..{:.1f} m\n",
        plan.tiles.size(), plan.rows, plan.cols, plan.tile_size_m, plan.overlap_m, plan.aoi.e0, plan.aoi.e1,
        plan.aoi.n0, plan.aoi.n1, plan.epsg, plan.h_min, plan.h_max);
    std::cout << fmt::format(
        "plan: {} runnable, {} flagged; {}..{} images per tile; worst affine residual {:.3f} px\n", runnable,
        plan.tiles.size() - std::size_t(runnable), min_images, max_images, worst);
    for (const auto& t : plan.tiles) {
      for (const auto& f : t.flags) std::cout << "plan: tile " << t.id << " flagged: " << f << "\n";
    }
    std::cout << "plan: written to " << a->out << "\n";
  });
}

}  // namespace satsplat::cli
