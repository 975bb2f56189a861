// `satsplat report OUT`: the page's path on stdout; a folder that is no run is one error line naming it, exit 1.

#include <gtest/gtest.h>

#include <filesystem>
#include <string>

#include "cli_helpers.h"
#include "report_fixture.h"

namespace satsplat::report {
namespace {
namespace fs = std::filesystem;

TEST(ReportCli, PrintsThePagesPathAndWritesIt) {
  const fs::path out = WriteTileFixture("cli", false);
  const auto r = testing::RunSatsplat("report " + out.string() + " --no-render");
  ASSERT_EQ(r.status, 0) << r.err;
  const fs::path page = out / "report" / "index.html";
  EXPECT_EQ(r.out, "report: " + page.string() + "\n");
  EXPECT_TRUE(fs::is_regular_file(page));
  EXPECT_FALSE(fs::exists(out / "novel")) << "--no-render renders nothing";
}

TEST(ReportCli, AFolderThatIsNoRunIsOneErrorLine) {
  const fs::path out = testing::FreshDir("report", "cli_empty");
  const auto r = testing::RunSatsplat("report " + out.string());
  EXPECT_EQ(r.status, 1);
  EXPECT_TRUE(r.out.empty()) << r.out;
  EXPECT_NE(r.err.find(out.string() + ": is neither a tile job's folder"), std::string::npos) << r.err;
  EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;
  EXPECT_FALSE(fs::exists(out / "report"));
}

}  // namespace
}  // namespace satsplat::report
