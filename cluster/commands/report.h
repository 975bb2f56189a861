#pragma once
// The run report with its novel views, shared by `satsplat report`, `reconstruct` and `demo`.

#include <filesystem>

namespace satsplat::cli {

// The report's novel views: an orbit of this many views at this elevation around the tile's centre (zoom 1,
// the training images' mean radiometry, no sun: `satsplat render MODEL --orbit 4 --elevation 45`).
inline constexpr int kReportNovelViews = 4;
inline constexpr double kReportNovelElevationDeg = 45.0;

// For a tile job (OUT/metrics.json): renders the novel views into OUT/novel/ when OUT/model.h5 exists and they
// are not there yet, and, for a synthetic scene (a synth_truth.json beside the truth DSM), the truth at the same
// cameras into OUT/novel_truth/; then writes the report (report/report.h). For a regional run, the report only.
// Returns the page's path.
std::filesystem::path WriteReportWithViews(const std::filesystem::path& out, bool render_views = true);

}  // namespace satsplat::cli
