// satsplat report OUT [--no-render]
//
// One self-contained HTML page (OUT/report/index.html) for a tile job's folder or a regional run's
// (src/report/report.h, docs/formats.md "The report").

#include "commands/report.h"

#include <fmt/format.h>

#include <CLI/CLI.hpp>
#include <iostream>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>

#include "commands/commands.h"
#include "commands/render.h"
#include "report/report.h"
#include "util/atomic_file.h"
#include "util/error.h"

namespace satsplat::cli {
namespace fs = std::filesystem;

fs::path WriteReportWithViews(const fs::path& out, bool render_views) {
  if (report::DetectRunKind(out) == report::RunKind::kTile && render_views) {
    const fs::path novel = out / report::kNovelDir, truth = out / report::kNovelTruthDir;
    if (!fs::exists(novel / "render.json") && fs::exists(out / "model.h5")) {
      RenderArgs a;
      a.model = (out / "model.h5").string();
      a.out = novel.string();
      a.orbit = kReportNovelViews;
      a.elevation = fmt::format("{:g}", kReportNovelElevationDeg);
      RunRender(a);
    }
    // A synthetic scene renders its truth at the model's cameras (the novel views' reference).
    const auto m = nlohmann::json::parse(ReadTextFile(out / "metrics.json"), nullptr, false);
    if (fs::exists(novel / "render.json") && !fs::exists(truth / "render.json") && m.is_object() &&
        m.contains("truth") && m["truth"].is_object()) {
      const fs::path scene = fs::path(m["truth"].value("dsm", "")).parent_path();
      if (!scene.empty() && fs::exists(scene / "synth_truth.json")) {
        RenderArgs a;
        a.truth = scene.string();
        a.out = truth.string();
        a.cameras = (novel / "render.json").string();
        RunRender(a);
      }
    }
  }
  return report::WriteReport(out);
}

void RegisterReportCommand(CLI::App& app) {
  CLI::App* cmd = app.add_subcommand(
      "report", "Write OUT/report/index.html: one self-contained page for a tile job or a regional run");
  auto out = std::make_shared<std::string>();
  auto no_render = std::make_shared<bool>(false);
  cmd->add_option("out", *out, "A tile job's folder (metrics.json) or a regional run's (status.json)")->required();
  cmd->add_flag("--no-render", *no_render, "Do not render the novel views (and their truth) that are missing");
  cmd->callback([out, no_render] {
    const fs::path page = WriteReportWithViews(*out, !*no_render);
    std::cout << "report: " << page.string() << "\n";
  });
}

}  // namespace satsplat::cli
