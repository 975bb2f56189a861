#include "report/report.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <string>

#include "io/raster.h"
#include "report_fixture.h"
#include "test_util.h"
#include "util/atomic_file.h"
#include "util/error.h"

namespace satsplat::report {
namespace {
namespace fs = std::filesystem;
using testing::FileErrorOf;

bool Contains(const std::string& s, const std::string& part) { return s.find(part) != std::string::npos; }

// Every picture the page links to is a file in the report folder that reads as an image; nothing is remote.
void ExpectPicturesPresent(const fs::path& page, std::size_t at_least) {
  const std::string html = ReadTextFile(page);
  EXPECT_FALSE(Contains(html, "http://") || Contains(html, "https://")) << "the page must not need the network";
  const auto srcs = ImageSources(html);
  EXPECT_GE(srcs.size(), at_least);
  for (const std::string& src : srcs) {
    ASSERT_FALSE(src.empty());
    EXPECT_FALSE(Contains(src, "..") || src.front() == '/') << src << ": not inside the report folder";
    const fs::path file = page.parent_path() / src;
    ASSERT_TRUE(fs::is_regular_file(file)) << src;
    EXPECT_EQ(io::RasterFile(file).bands(), 3) << src;
  }
}

TEST(Report, ImageSourcesAreTheImgElementsSrcInOrder) {
  const std::string html =
      "<p>x</p><img src=\"a.png\" alt=\"a\"><IMG class=\"v\" src=\"b c.png\"><a href=\"d.png\">d</a>"
      "<img alt=\"n\" src=\"\">";
  EXPECT_EQ(ImageSources(html), (std::vector<std::string>{"a.png", "b c.png", ""}));
}

TEST(Report, TileJobWithTruthHasDsmErrorViewsTablesTimingsAndConfig) {
  const fs::path out = WriteTileFixture("truth", true);
  const fs::path page = WriteTileReport(out);
  EXPECT_EQ(page, out / "report" / "index.html");
  const std::string html = ReadTextFile(page);
  // final and initial DSM with their error maps, 3 training images, 3 renders
  ExpectPicturesPresent(page, 4 + 6);
  for (const char* png : {"final_dsm.png", "final_error.png", "initial_dsm.png", "initial_error.png",
                          "view_IMG_0.png", "render_IMG_0.png"})
    EXPECT_TRUE(Contains(html, std::string("src=\"") + png + "\"")) << png;
  // The error map of the final DSM is the quicklook with its legend, at the DSM's size.
  const io::MapLayout l = io::LegendLayout(kFixturePx, kFixturePx, kFixtureGsd);
  EXPECT_EQ(io::RasterFile(out / "report" / "final_error.png").width(), l.width);
  // The image metrics of the renders against the training images: one row per view and the mean.
  EXPECT_TRUE(Contains(html, "render vs training image"));
  EXPECT_TRUE(Contains(html, ">IMG_2.png<"));
  EXPECT_TRUE(Contains(html, "<b>mean</b>"));
  EXPECT_TRUE(Contains(html, "0.300")) << "the DSM table's MAE of 0.3 m";
  EXPECT_TRUE(Contains(html, ">optimise<") && Contains(html, ">61.2<")) << "the stage timings";
  EXPECT_TRUE(Contains(html, "<b>61.8</b>")) << "their total";
  EXPECT_TRUE(Contains(html, "iterations = 200 # &lt;b&gt;not markup&lt;/b&gt;")) << "job.toml, escaped";
  // What this job lacks is said, not an error.
  EXPECT_TRUE(Contains(html, "No refine stage"));
  EXPECT_TRUE(Contains(html, "No novel views"));
  EXPECT_TRUE(Contains(html, "No stereo stage"));
  EXPECT_FALSE(Contains(html, "No ground-truth DSM"));
  // Nothing but the report folder was added.
  for (const auto& e : fs::directory_iterator(out)) EXPECT_NE(e.path().filename().string()[0], '.') << e.path();
}

TEST(Report, WithoutTruthTheErrorMapsAreOmittedWithALine) {
  const fs::path out = WriteTileFixture("no_truth", false);
  fs::remove_all(out / "views");
  const fs::path page = WriteReport(out);
  const std::string html = ReadTextFile(page);
  ExpectPicturesPresent(page, 2 + 3);
  EXPECT_TRUE(Contains(html, "src=\"final_dsm.png\"") && Contains(html, "src=\"initial_dsm.png\""));
  EXPECT_FALSE(Contains(html, "_error.png"));
  EXPECT_TRUE(Contains(html, "No ground-truth DSM"));
  EXPECT_TRUE(Contains(html, "No training images (views/)"));
  EXPECT_FALSE(Contains(html, "render vs training image"));
}

TEST(Report, NovelViewsWithTheirTruthAreShownAndScored) {
  const fs::path out = WriteTileFixture("novel", false);
  for (const char* dir : {kNovelDir, kNovelTruthDir}) {
    WriteFixturePng(out / dir / "view_000.png", dir == std::string(kNovelDir) ? 4 : 5);
    const nlohmann::json r = {{"format", "satsplat-render"},
                              {"views",
                               {{{"name", "view_000"},
                                 {"png", "view_000.png"},
                                 {"azimuth_deg", 90.0},
                                 {"elevation_deg", 45.0},
                                 {"zoom", 1.0}}}}};
    WriteTextAtomically(out / dir / "render.json", r.dump());
  }
  const fs::path page = WriteTileReport(out);
  const std::string html = ReadTextFile(page);
  ExpectPicturesPresent(page, 2 + 6 + 2);
  EXPECT_TRUE(Contains(html, "src=\"novel_view_000.png\"") && Contains(html, "src=\"novel_truth_view_000.png\""));
  EXPECT_TRUE(Contains(html, "azimuth 90, elevation 45, zoom 1"));
  EXPECT_TRUE(Contains(html, "model vs truth render"));
}

TEST(Report, RerunReplacesTheReportAndBadInputLeavesThePreviousOne) {
  const fs::path out = WriteTileFixture("rerun", false);
  const fs::path page = WriteTileReport(out);
  WriteTextAtomically(out / "report" / "stale.png", "x");
  WriteTileReport(out);
  EXPECT_FALSE(fs::exists(out / "report" / "stale.png")) << "the folder is replaced as a whole";
  const std::string before = ReadTextFile(page);
  // A broken stage record: one error naming it, the previous report untouched, no temporary left.
  WriteTextAtomically(out / "stages.json", "{not json");
  const std::string msg = FileErrorOf([&] { WriteTileReport(out); });
  EXPECT_TRUE(Contains(msg, (out / "stages.json").string()) && Contains(msg, "JSON")) << msg;
  EXPECT_EQ(ReadTextFile(page), before);
  for (const auto& e : fs::directory_iterator(out)) EXPECT_NE(e.path().filename().string()[0], '.') << e.path();
}

TEST(Report, AFolderThatIsNoRunIsAFileErrorNamingIt) {
  const fs::path out = testing::FreshDir("report", "empty");
  std::string msg = FileErrorOf([&] { WriteReport(out); });
  EXPECT_TRUE(Contains(msg, out.string()) && Contains(msg, "metrics.json")) << msg;
  EXPECT_FALSE(fs::exists(out / "report"));
  WriteTextAtomically(out / "metrics.json", R"({"format": "something-else"})");
  msg = FileErrorOf([&] { WriteReport(out); });
  EXPECT_TRUE(Contains(msg, (out / "metrics.json").string()) && Contains(msg, "not a satsplat metrics")) << msg;
  EXPECT_FALSE(fs::exists(out / "report"));
}

TEST(Report, RegionalRunGridIsColouredByStateWithScoresAndLinks) {
  const fs::path out = testing::FreshDir("report", "regional");
  const nlohmann::json plan = {{"format", "satsplat-plan"},
                               {"rows", 1},
                               {"cols", 3},
                               {"tiles",
                                {{{"id", "r000_c000"}, {"row", 0}, {"col", 0}},
                                 {{"id", "r000_c001"}, {"row", 0}, {"col", 1}},
                                 {{"id", "r000_c002"}, {"row", 0}, {"col", 2}}}}};
  WriteTextAtomically(out / "plan.json", plan.dump());
  const nlohmann::json status = {
      {"format", "satsplat-run-status"},
      {"counts", {{"done", 1}, {"failed", 1}, {"pending", 1}}},
      {"tiles", {{{"id", "r000_c000"}, {"state", "done"}}, {{"id", "r000_c001"}, {"state", "failed"}}}}};
  WriteTextAtomically(out / "status.json", status.dump());
  fs::create_directories(out / "tiles" / "r000_c000" / "report");
  WriteTextAtomically(out / "tiles" / "r000_c000" / "metrics.json", R"({"mae_reg_m": 1.234})");
  WriteTextAtomically(out / "tiles" / "r000_c000" / "report" / "index.html", "<html></html>");
  EXPECT_EQ(DetectRunKind(out), RunKind::kRegional);
  const std::string html = ReadTextFile(WriteReport(out));
  EXPECT_TRUE(
      Contains(html, "background:#b7e1b0\"><a href=\"../tiles/r000_c000/report/index.html\">r000_c000</a>"))
      << html;
  EXPECT_TRUE(Contains(html, "1.234 m"));
  EXPECT_TRUE(Contains(html, "background:#f2a7a0\">r000_c001<br>failed"));
  EXPECT_TRUE(Contains(html, "background:#e3e3e3\">r000_c002<br>pending"));
  EXPECT_TRUE(Contains(html, "No mosaic yet"));
  // A plan whose tile lies outside its grid is an error naming the plan.
  WriteTextAtomically(out / "plan.json",
                      R"({"rows": 1, "cols": 1, "tiles": [{"id": "r000_c004", "row": 0, "col": 4}]})");
  const std::string msg = FileErrorOf([&] { WriteReport(out); });
  EXPECT_TRUE(Contains(msg, (out / "plan.json").string()) && Contains(msg, "outside the grid")) << msg;
}

}  // namespace
}  // namespace satsplat::report
