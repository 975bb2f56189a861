#pragma once
// The model's DSM (docs/architecture.md, "The optimisation (src/optim) and the tile job (jobs)"): a nadir
// orthographic render of the median altitude on the DSM grid (export.dsm_gsd_m) over the tile box, where the
// surface is opaque (alpha > 0.5), leaving out facade surfels, the other cells filled (export.fill_holes); a
// GeoTIFF in the tile's UTM zone, nodata kDsmNodata, with a mask layer that flags the filled cells.

#include <cstdint>
#include <filesystem>

#include "jobs/job_context.h"

namespace satsplat::jobs {

// Nodata of exported DSMs (as DFC2019 and the synth truth).
inline constexpr float kDsmNodata = -9999.0f;
// Surfels whose normal is within acos(0.25) = 75.5 deg of horizontal are facades for the DSM export.
inline constexpr float kDsmMinNormalZ = 0.25f;

// The fill of the DSM's holes (export.fill_holes): the cells where the render's alpha is at most kDsmMinAlpha
// (no opaque surface seen from above: gaps between surfels, pruned areas, the tile's rim) take the value of the
// onion-peel mean of their measured 8-neighbours (photogrammetry::FillDsmHoles, as gdal_fillnodata's), so that
// the DSM is complete and its MAE is not that of the measured part only (a sparser DSM scored better).
inline constexpr const char* kDsmFillMethod = "onion-peel mean of the measured 8-neighbours";
// A cell is measured when the nadir render's alpha exceeds this (the surface is opaque there).
inline constexpr float kDsmMinAlpha = 0.5f;
// The mask layer beside the DSM (ModelDsmMaskPath): byte per cell, kDsmMaskMeasured or kDsmMaskFilled, or
// kDsmMaskEmpty where the DSM holds nodata (a hole not filled).
inline constexpr int kDsmMaskMeasured = 0;
inline constexpr int kDsmMaskFilled = 1;
inline constexpr int kDsmMaskEmpty = 255;

struct ModelDsmStats {
  std::int64_t cells = 0;     // of the grid
  std::int64_t measured = 0;  // alpha > kDsmMinAlpha
  std::int64_t filled = 0;    // holes filled (0 when export.fill_holes is false)
  double measured_fraction() const { return cells > 0 ? double(measured) / double(cells) : 0.0; }
};

// `dsm.tif` -> `dsm_mask.tif`: the mask layer's path beside a DSM.
std::filesystem::path ModelDsmMaskPath(const std::filesystem::path& dsm_path);

// Writes the DSM and its mask layer (ModelDsmMaskPath(path)) atomically, the DSM's holes filled when
// export.fill_holes; FileError naming the file when it cannot be written.
ModelDsmStats WriteModelDsm(const JobContext& ctx, const optim::SceneModel& model,
                            const std::filesystem::path& path);

}  // namespace satsplat::jobs
