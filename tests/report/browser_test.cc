// The report in a real browser: Debian's chromium, headless, takes a screenshot of the page from its file URL
// (no network); the pictures it shows are there (colour on the screenshot, where the page itself is black, grey
// and white). Skipped where chromium is not installed (cluster/install-deps.sh installs it).

#include <gtest/gtest.h>

#include <cstdlib>
#include <filesystem>
#include <string>

#include "io/raster.h"
#include "report/report.h"
#include "report_fixture.h"
#include "util/atomic_file.h"

namespace satsplat::report {
namespace {
namespace fs = std::filesystem;

// The screenshot's size, pixels, and the least count of coloured pixels that says the pictures were drawn (the
// fixture's DSM and error quicklooks alone are thousands).
constexpr int kWindowW = 1200, kWindowH = 1600;
constexpr int kMinColouredPixels = 2000;
// A pixel is coloured when its channels spread by more than this (text and rules are grey).
constexpr float kColourSpread = 40.0f;
// The browser's own time limit, seconds (a hung browser fails the test rather than the run).
constexpr int kBrowserTimeoutS = 120;

bool HaveChromium() { return std::system("command -v chromium > /dev/null 2>&1") == 0; }

TEST(ReportBrowser, HeadlessChromiumRendersThePageWithItsPictures) {
  if (!HaveChromium()) GTEST_SKIP() << "chromium is not installed (cluster/install-deps.sh)";
  const fs::path out = WriteTileFixture("browser", true);
  const fs::path page = fs::absolute(WriteTileReport(out));
  const fs::path shot = out / "screenshot.png";
  const std::string cmd = "timeout " + std::to_string(kBrowserTimeoutS) +
                          " chromium --headless --no-sandbox --disable-gpu --hide-scrollbars --window-size=" +
                          std::to_string(kWindowW) + "," + std::to_string(kWindowH) +
                          " --screenshot=" + shot.string() + " file://" + page.string() + " > " +
                          (out / "chromium.log").string() + " 2>&1";
  ASSERT_EQ(std::system(cmd.c_str()), 0) << cmd << "\n" << ReadTextFile(out / "chromium.log");
  ASSERT_TRUE(fs::exists(shot)) << ReadTextFile(out / "chromium.log");
  const io::RasterFile f(shot);
  EXPECT_EQ(f.width(), kWindowW);
  EXPECT_EQ(f.height(), kWindowH);
  const io::Image img = f.Read({1, 2, 3});
  int coloured = 0;
  for (int r = 0; r < img.height; ++r)
    for (int c = 0; c < img.width; ++c) {
      const float a = img.at(0, r, c), b = img.at(1, r, c), d = img.at(2, r, c);
      coloured += std::max({a, b, d}) - std::min({a, b, d}) > kColourSpread;
    }
  EXPECT_GT(coloured, kMinColouredPixels) << "the pictures did not show";
  // Every picture the page links to exists beside it.
  for (const std::string& src : ImageSources(ReadTextFile(page)))
    EXPECT_TRUE(fs::is_regular_file(page.parent_path() / src)) << src;
}

}  // namespace
}  // namespace satsplat::report
