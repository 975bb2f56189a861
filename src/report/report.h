#pragma once
// `satsplat report OUT`: one self-contained HTML page for a reconstruction (a tile job's OUT folder) or a regional
// run (`satsplat run`'s OUT with status.json and tiles/), written to OUT/report/index.html with its pictures
// beside it in OUT/report/ (relative links; no network, no external CSS, scripts or fonts). The whole folder is
// written under a temporary name and renamed into place. What the run lacks (no ground truth, no refine stage, no
// novel views, no held-out views) is left out with a line saying so (docs/formats.md, "The report").

#include <filesystem>
#include <string>
#include <vector>

namespace satsplat::report {

// The report's folder in OUT and its page.
inline constexpr const char* kReportDir = "report";
inline constexpr const char* kReportPage = "index.html";
// Training views shown beside their renders (the first ones by name): the page stays light for jobs of many
// images; the image metrics table still scores every view.
inline constexpr int kMaxShownViews = 8;
// Where a tile job's novel views and their truth renders live, when something rendered them (`satsplat report`
// and `satsplat demo` do, with `satsplat render`): OUT/novel/render.json, OUT/novel_truth/render.json.
inline constexpr const char* kNovelDir = "novel";
inline constexpr const char* kNovelTruthDir = "novel_truth";

enum class RunKind { kTile, kRegional };

// A regional run when OUT has status.json, a tile job when it has metrics.json. Throws FileError naming OUT when
// it is neither (or does not exist).
RunKind DetectRunKind(const std::filesystem::path& out);

// Writes OUT/report/ for a tile job (OUT/metrics.json required) and returns the page's path. Throws FileError
// naming the file for an unreadable metrics.json, stages.json, stereo report or image; the previous report (if
// any) is then left as it was.
std::filesystem::path WriteTileReport(const std::filesystem::path& out);

// Writes OUT/report/ for a regional run (OUT/status.json and OUT/plan.json required): the tile grid coloured by
// state, each tile's DSM score and a link to its own report when it has one.
std::filesystem::path WriteRegionalReport(const std::filesystem::path& out);

// DetectRunKind, then the matching writer.
std::filesystem::path WriteReport(const std::filesystem::path& out);

// The src attributes of the page's <img> elements, in order (for the checks that every picture exists).
std::vector<std::string> ImageSources(const std::string& html);

}  // namespace satsplat::report
