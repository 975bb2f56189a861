#pragma once
// The model's DSM (docs/architecture.md, "The optimisation (src/optim) and the tile job (jobs)"): a nadir
// orthographic render of the median altitude on the DSM grid (export.dsm_gsd_m) over the tile box, where the
// surface is opaque (alpha > 0.5), leaving out facade surfels; a GeoTIFF in the tile's UTM zone, nodata
// kDsmNodata.

#include <filesystem>

#include "jobs/job_context.h"

namespace satsplat::jobs {

// Nodata of exported DSMs (as DFC2019 and the synth truth).
inline constexpr float kDsmNodata = -9999.0f;
// Surfels whose normal is within acos(0.25) = 75.5 deg of horizontal are facades for the DSM export.
inline constexpr float kDsmMinNormalZ = 0.25f;

// Writes the DSM atomically; FileError naming `path` when it cannot be written.
void WriteModelDsm(const JobContext& ctx, const optim::SceneModel& model, const std::filesystem::path& path);

}  // namespace satsplat::jobs
