#include "report/report.h"

#include <fmt/format.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <map>
#include <nlohmann/json.hpp>
#include <optional>
#include <regex>
#include <sstream>

#include "eval/dsm_eval.h"
#include "eval/image_eval.h"
#include "io/quicklook.h"
#include "io/raster.h"
#include "util/atomic_file.h"
#include "util/error.h"
#include "util/time.h"

namespace satsplat::report {
namespace fs = std::filesystem;
using nlohmann::json;

namespace {

// The page's style: plain, readable, printable; no external resources.
constexpr const char* kStyle = R"(body{font-family:sans-serif;margin:1.5em;max-width:1200px;color:#222}
h1{font-size:1.5em}h2{font-size:1.2em;border-bottom:1px solid #ccc;padding-bottom:.2em;margin-top:1.5em}
table{border-collapse:collapse;margin:.5em 0}td,th{border:1px solid #ccc;padding:.2em .5em;text-align:right}
th{background:#f3f3f3}td.l,th.l{text-align:left}figure{display:inline-block;margin:.3em;vertical-align:top}
figcaption{font-size:.85em;text-align:center}img{max-width:100%;image-rendering:pixelated}
img.v{width:256px}p.missing{color:#666;font-style:italic}pre{background:#f6f6f6;padding:.5em;font-size:.8em;
overflow:auto;max-height:30em}td.tile{width:7em;height:4em;text-align:center;font-size:.85em}
.tile a{color:inherit}
)";

// Colours of the regional grid's tiles by state.
const std::map<std::string, std::string>& StateColours() {
  static const std::map<std::string, std::string> colours{{"done", "#b7e1b0"},
                                                          {"failed", "#f2a7a0"},
                                                          {"running", "#ffe08a"},
                                                          {"pending", "#e3e3e3"},
                                                          {"skipped", "#ffffff"}};
  return colours;
}

std::string Escape(const std::string& text) {
  std::string out;
  out.reserve(text.size());
  for (const char c : text) {
    switch (c) {
      case '&':
        out += "&amp;";
        break;
      case '<':
        out += "&lt;";
        break;
      case '>':
        out += "&gt;";
        break;
      case '"':
        out += "&quot;";
        break;
      default:
        out += c;
    }
  }
  return out;
}

json ReadJson(const fs::path& path) {
  try {
    return json::parse(ReadTextFile(path));
  } catch (const json::exception& e) {
    FailFile(path.string(), "is not valid JSON: {}", e.what());
  }
}

std::string Number(const json& j, const char* key, const char* format = "{:.3f}") {
  if (!j.is_object() || !j.contains(key) || !j[key].is_number()) return "-";
  return fmt::format(fmt::runtime(format), j[key].get<double>());
}

std::string Missing(const std::string& why) { return "<p class=\"missing\">" + Escape(why) + "</p>\n"; }

std::string Figure(const std::string& src, const std::string& caption, const std::string& cls = "") {
  return fmt::format("<figure><img src=\"{}\"{} alt=\"{}\"><figcaption>{}</figcaption></figure>\n", Escape(src),
                     cls.empty() ? "" : " class=\"" + cls + "\"", Escape(caption), Escape(caption));
}

std::string Page(const std::string& title, const std::string& body) {
  return "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>" + Escape(title) +
         "</title>\n<style>" + kStyle + "</style></head>\n<body>\n<h1>" + Escape(title) + "</h1>\n" + body +
         "</body></html>\n";
}

std::string NowUtc() {
  const double s = std::chrono::duration<double>(std::chrono::system_clock::now().time_since_epoch()).count();
  UtcTime t = UtcTime::FromPosixSeconds(std::floor(s));
  return t.Iso8601();
}

// A DSM file as heights (nodata NaN) with its cell size.
struct HeightGrid {
  std::vector<float> z;
  int width = 0, height = 0;
  double pixel_x_m = 1, pixel_y_m = 1;
};

HeightGrid ReadHeights(const fs::path& path) {
  const io::RasterFile f(path);
  const io::Image img = f.Read({1});
  HeightGrid g;
  g.width = img.width;
  g.height = img.height;
  g.z.assign(img.data.begin(), img.data.end());
  if (const auto nd = f.nodata()) {
    for (float& v : g.z)
      if (v == float(*nd)) v = std::numeric_limits<float>::quiet_NaN();
  }
  if (const auto geo = f.georeference()) {
    g.pixel_x_m = std::abs(geo->geotransform[1]);
    g.pixel_y_m = std::abs(geo->geotransform[5]);
  }
  if (!(g.pixel_x_m > 0) || !(g.pixel_y_m > 0)) FailFile(path.string(), "has no usable pixel size");
  return g;
}

// Copies a picture into the report folder under `name`; returns the relative link.
std::string CopyPicture(const fs::path& from, const fs::path& dir, const std::string& name) {
  std::error_code ec;
  fs::copy_file(from, dir / name, fs::copy_options::overwrite_existing, ec);
  if (ec) FailFile(from.string(), "cannot be copied into the report: {}", ec.message());
  return name;
}

// Writes the page and its pictures (made by fill(dir)) into a hidden folder beside OUT/report, then swaps it in.
fs::path WriteReportFolder(const fs::path& out, const std::function<std::string(const fs::path& dir)>& fill) {
  const fs::path final_dir = out / kReportDir;
  const fs::path tmp = out / fmt::format(".{}-tmp-{}", kReportDir, ::getpid());
  std::error_code ec;
  fs::remove_all(tmp, ec);
  fs::create_directories(tmp, ec);
  if (ec) FailFile(tmp.string(), "cannot create the report folder: {}", ec.message());
  try {
    const std::string html = fill(tmp);
    WriteTextAtomically(tmp / kReportPage, html);
  } catch (...) {
    fs::remove_all(tmp, ec);
    throw;
  }
  const fs::path old = out / fmt::format(".{}-old-{}", kReportDir, ::getpid());
  fs::remove_all(old, ec);
  if (fs::exists(final_dir)) {
    fs::rename(final_dir, old, ec);
    if (ec) FailFile(final_dir.string(), "cannot replace the previous report: {}", ec.message());
  }
  fs::rename(tmp, final_dir, ec);
  if (ec) FailFile(final_dir.string(), "cannot move the report into place: {}", ec.message());
  fs::remove_all(old, ec);
  return final_dir / kReportPage;
}

std::string ImageScoresTable(const eval::ImageEvalReport& r, const std::string& what) {
  std::string s = "<table><tr><th class=\"l\">" + Escape(what) +
                  "</th><th>PSNR (dB)</th><th>PSNR hist. matched (dB)</th><th>SSIM</th><th>CW-SSIM</th></tr>\n";
  const auto num = [](double v, const char* format) {
    return std::isfinite(v) ? fmt::format(fmt::runtime(format), v) : std::string("-");
  };
  const auto row = [&](const std::string& name, const eval::ImageScores& x, bool bold) {
    const char* b0 = bold ? "<b>" : "";
    const char* b1 = bold ? "</b>" : "";
    s += fmt::format("<tr><td class=\"l\">{}{}{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td></tr>\n", b0,
                     Escape(name), b1, num(x.psnr_db, "{:.2f}"), num(x.psnr_hist_db, "{:.2f}"),
                     num(x.ssim, "{:.4f}"), num(x.cw_ssim, "{:.4f}"));
  };
  for (const auto& im : r.images) row(im.name, im.scores, false);
  row("mean", r.mean, true);
  return s + "</table>\n";
}

// The DSM section: final and initial DSM side by side (the truth's colour stretch where there is a truth, else
// the final DSM's), their error maps where there is a truth, and the metrics table.
std::string DsmSection(const fs::path& out, const json& m, const fs::path& dir) {
  std::string s = "<h2>DSM</h2>\n";
  const fs::path final_dsm = out / "dsm.tif";
  if (!fs::exists(final_dsm)) return s + Missing("No exported DSM (dsm.tif) in this folder.");
  fs::path init_dsm;
  if (m.contains("init_dsm") && m["init_dsm"].is_string()) init_dsm = m["init_dsm"].get<std::string>();
  if (init_dsm.empty() || !fs::exists(init_dsm)) {
    for (const fs::path& p : {out / "stereo" / "dsm.tif", out / "initialise" / "dsm.tif"})
      if (fs::exists(p)) {
        init_dsm = p;
        break;
      }
  }
  std::optional<eval::DsmEvalInputs> truth;
  if (m.contains("truth") && m["truth"].is_object() && m["truth"].value("dsm", "") != "" &&
      fs::exists(m["truth"].value("dsm", ""))) {
    eval::DsmEvalInputs in;
    in.gt = m["truth"]["dsm"].get<std::string>();
    const std::string txt = m["truth"].value("dsm_txt", ""), cls = m["truth"].value("cls", "");
    if (!txt.empty() && fs::exists(txt)) in.gt_txt = txt;
    if (!cls.empty() && fs::exists(cls)) in.cls = cls;
    truth = in;
  }
  std::string figures;
  const auto picture = [&](const fs::path& dsm, const std::string& stem, const std::string& caption,
                           const io::ReliefOptions& relief) {
    if (truth) {
      eval::DsmEvalInputs in = *truth;
      in.pred = dsm;
      const eval::DsmQuicklookPaths p = eval::WriteDsmQuicklooks(eval::EvaluateDsmFiles(in, {}), dir, stem);
      figures += Figure(p.dsm_png.filename().string(), caption);
      figures += Figure(p.error_png.filename().string(), caption + ": error against the truth (registered)");
    } else {
      const HeightGrid g = ReadHeights(dsm);
      io::WritePng(dir / (stem + "_dsm.png"),
                   io::HeightQuicklook(g.z, g.width, g.height, g.pixel_x_m, g.pixel_y_m, relief));
      figures += Figure(stem + "_dsm.png", caption);
    }
  };
  io::ReliefOptions relief;  // without a truth: both DSMs in the final one's stretch
  if (!truth) {
    const HeightGrid g = ReadHeights(final_dsm);
    std::tie(relief.low_m, relief.high_m) = io::ReliefRange(g.z, relief);
  }
  picture(final_dsm, "final", "final DSM (dsm.tif)", relief);
  s += "<div>" + figures + "</div>\n";
  figures.clear();
  if (!init_dsm.empty()) {
    picture(
        init_dsm, "initial",
        "initial DSM (" + init_dsm.parent_path().filename().string() + "/" + init_dsm.filename().string() + ")",
        relief);
    s += "<div>" + figures + "</div>\n";
  } else {
    s += Missing("No initial DSM recorded: the initial DSM is not shown.");
  }
  if (!truth) s += Missing("No ground-truth DSM for this dataset: the error maps and DSM scores are omitted.");
  if (m.contains("dsm_eval") && m["dsm_eval"].is_object()) {
    s += "<table><tr><th class=\"l\">DSM</th><th>MAE reg. (m)</th><th>MAE (m)</th><th>RMSE (m)</th><th>median AE "
         "(m)</th><th>completeness (1 m)</th></tr>\n";
    for (const auto& [key, label] :
         std::vector<std::pair<std::string, std::string>>{{"exported", "final (dsm.tif)"},
                                                          {"initial_dsm", "initial DSM"},
                                                          {"initial_model", "initial model"}}) {
      if (!m["dsm_eval"].contains(key)) continue;
      const json& e = m["dsm_eval"][key];
      s += fmt::format("<tr><td class=\"l\">{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td></tr>\n",
                       Escape(label), Number(e, "mae_reg_m"), Number(e, "mae_m"), Number(e, "rmse_m"),
                       Number(e, "median_ae_m"), Number(e, "completeness"));
    }
    s += "</table>\n";
  }
  if (m.contains("refine_mae_reg_before_m")) {
    s += fmt::format("<p>Refine stage: DSM MAE reg. {} m before, {} m after.</p>\n",
                     Number(m, "refine_mae_reg_before_m"), Number(m, "refine_mae_reg_after_m"));
  } else {
    s += Missing("No refine stage in this job (or no truth to score it).");
  }
  s += fmt::format("<p>Measured fraction of the DSM {}; filled cells {}; fill: {}.</p>\n",
                   Number(m, "dsm_measured_fraction"), m.value("dsm_filled_cells", 0),
                   Escape(m.value("dsm_fill", std::string("-"))));
  return s;
}

std::vector<std::string> PngNames(const fs::path& dir) {
  std::vector<std::string> names;
  if (!fs::is_directory(dir)) return names;
  for (const auto& e : fs::directory_iterator(dir)) {
    if (e.is_regular_file() && e.path().extension() == ".png") names.push_back(e.path().filename().string());
  }
  std::sort(names.begin(), names.end());
  return names;
}

// The image metrics of renders against images, over `masks` where that folder exists.
std::string PairScoresTable(const fs::path& renders, const fs::path& views, const fs::path& masks,
                            const std::string& caption) {
  return ImageScoresTable(eval::EvaluateImageFolders(eval::FolderPair(
                              renders, views, fs::is_directory(masks) ? std::optional(masks) : std::nullopt)),
                          caption);
}

// One row: the image (when there is one) beside its render, copied in as <prefix>view_ and <prefix>render_.
std::string ImageBesideRender(const fs::path& views, const fs::path& renders, const std::string& name,
                              const fs::path& dir, const std::string& prefix, const std::string& what) {
  std::string s = "<div>";
  if (fs::exists(views / name))
    s += Figure(CopyPicture(views / name, dir, prefix + "view_" + name), name + ": " + what, "v");
  s += Figure(CopyPicture(renders / name, dir, prefix + "render_" + name), name + ": render", "v");
  return s + "</div>\n";
}

std::string ViewsSection(const fs::path& out, const json& m, const fs::path& dir) {
  std::string s = "<h2>Training views and their renders</h2>\n";
  s += fmt::format("<p>Training-view PSNR (the optimiser's): {} dB before, {} dB after optimisation.</p>\n",
                   Number(m, "psnr_before_db", "{:.2f}"), Number(m, "psnr_after_db", "{:.2f}"));
  const fs::path views = out / "views", renders = out / "renders";
  const std::vector<std::string> rendered = PngNames(renders);
  if (rendered.empty()) return s + Missing("No renders of the training views (export.renders = false).");
  if (PngNames(views).empty()) {
    s += Missing("No training images (views/) in this folder: the renders are shown alone, unscored.");
  } else {
    // Over the pixels that see the tile (masks/, as the optimiser's losses), where the job wrote them.
    s += PairScoresTable(renders, views, out / "masks", "render vs training image");
  }
  const int shown = std::min<int>(kMaxShownViews, int(rendered.size()));
  if (shown < int(rendered.size())) s += fmt::format("<p>The first {} of {} views:</p>\n", shown, rendered.size());
  for (int i = 0; i < shown; ++i) {
    s += ImageBesideRender(views, renders, rendered[std::size_t(i)], dir, "", "training image");
  }
  return s;
}

std::string NovelSection(const fs::path& out, const fs::path& dir) {
  std::string s = "<h2>Novel views</h2>\n";
  const fs::path novel = out / kNovelDir, truth = out / kNovelTruthDir;
  if (!fs::exists(novel / "render.json"))
    return s + Missing("No novel views (" + std::string(kNovelDir) +
                       "/render.json): `satsplat report` renders them from model.h5.");
  const json r = ReadJson(novel / "render.json");
  const bool has_truth = fs::exists(truth / "render.json");
  if (has_truth) {
    s += ImageScoresTable(eval::EvaluateImageFolders(eval::FolderPair(novel, truth)), "model vs truth render");
  } else {
    s += Missing("No truth renders of the novel views (" + std::string(kNovelTruthDir) +
                 "/): only a synthetic scene has them.");
  }
  for (const auto& v : r.value("views", json::array())) {
    const std::string png = fs::path(v.value("png", "")).filename().string();
    if (png.empty() || !fs::exists(novel / png)) continue;
    const std::string angles = fmt::format("azimuth {:g}, elevation {:g}, zoom {:g}", v.value("azimuth_deg", 0.0),
                                           v.value("elevation_deg", 90.0), v.value("zoom", 1.0));
    s += "<div>";
    s += Figure(CopyPicture(novel / png, dir, "novel_" + png), png + ": model, " + angles, "v");
    if (has_truth && fs::exists(truth / png))
      s += Figure(CopyPicture(truth / png, dir, "novel_truth_" + png), png + ": truth", "v");
    s += "</div>\n";
  }
  return s;
}

std::string HeldOutSection(const fs::path& out, const fs::path& dir) {
  std::string s = "<h2>Held-out views</h2>\n";
  const fs::path renders = out / "heldout" / "renders", views = out / "heldout" / "views";
  const std::vector<std::string> names = PngNames(renders);
  if (names.empty()) return s + Missing("No held-out views (the dataset's test.txt lists none over this tile).");
  s += "<p>Rendered with the training images' mean radiometry; scored over the pixels that see the tile "
       "(the histogram-matched PSNR is the paper's figure).</p>\n";
  s += PairScoresTable(renders, views, out / "heldout" / "masks", "held-out render vs image");
  for (const std::string& name : names)
    s += ImageBesideRender(views, renders, name, dir, "heldout_", "held-out image");
  return s;
}

std::string StereoSection(const fs::path& out) {
  std::string s = "<h2>Stereo (initial DSM)</h2>\n";
  const fs::path path = out / "stereo" / "report.json";
  if (!fs::exists(path)) return s + Missing("No stereo stage in this job.");
  const json r = ReadJson(path);
  s += fmt::format(
      "<table><tr><th class=\"l\">pairs</th><td>{}</td></tr><tr><th class=\"l\">tie-point "
      "tracks</th><td>{}</td></tr>"
      "<tr><th class=\"l\">bias RMS before / after (px)</th><td>{} / {}</td></tr>"
      "<tr><th class=\"l\">completeness before filling</th><td>{}</td></tr>"
      "<tr><th class=\"l\">GSD (m)</th><td>{}</td></tr><tr><th class=\"l\">seconds</th><td>{}</td></tr></table>\n",
      r.value("pairs", json::array()).size(), r.value("tie_point_tracks", 0), Number(r, "bias_rms_before_px"),
      Number(r, "bias_rms_after_px"), Number(r, "completeness"), Number(r, "gsd_m", "{:g}"),
      Number(r, "seconds", "{:.1f}"));
  return s;
}

std::string TimingsSection(const fs::path& out) {
  std::string s = "<h2>Timings</h2>\n";
  const fs::path path = out / "stages.json";
  if (!fs::exists(path)) return s + Missing("No stage records (stages.json).");
  const json r = ReadJson(path);
  double total = 0;
  s += "<table><tr><th class=\"l\">stage</th><th>seconds</th><th class=\"l\">completed (UTC)</th></tr>\n";
  for (const auto& st : r.value("stages", json::array())) {
    const double sec = st.value("seconds", 0.0);
    total += sec;
    s += fmt::format("<tr><td class=\"l\">{}</td><td>{:.1f}</td><td class=\"l\">{}</td></tr>\n",
                     Escape(st.value("name", "")), sec, Escape(st.value("completed_utc", "")));
  }
  return s +
         fmt::format("<tr><td class=\"l\"><b>total</b></td><td><b>{:.1f}</b></td><td></td></tr></table>\n", total);
}

std::string ConfigSection(const fs::path& out) {
  std::string s = "<h2>Configuration (job.toml)</h2>\n";
  const fs::path path = out / "job.toml";
  if (!fs::exists(path)) return s + Missing("No job.toml in this folder.");
  return s + "<pre>" + Escape(ReadTextFile(path)) + "</pre>\n";
}

}  // namespace

RunKind DetectRunKind(const fs::path& out) {
  if (fs::exists(out / "status.json")) return RunKind::kRegional;
  if (fs::exists(out / "metrics.json")) return RunKind::kTile;
  if (!fs::is_directory(out)) FailFile(out.string(), "is not a folder");
  FailFile(out.string(),
           "is neither a tile job's folder (no metrics.json: the job has not finished) nor a regional run's (no "
           "status.json)");
}

fs::path WriteTileReport(const fs::path& out) {
  const json m = ReadJson(out / "metrics.json");
  if (m.value("format", "") != "satsplat-metrics")
    FailFile((out / "metrics.json").string(), "is not a satsplat metrics file (format '{}')",
             m.value("format", ""));
  return WriteReportFolder(out, [&](const fs::path& dir) {
    std::string body = fmt::format("<p>Folder <code>{}</code>, report written {}.</p>\n",
                                   Escape(fs::absolute(out).lexically_normal().string()), NowUtc());
    body += fmt::format(
        "<table><tr><th class=\"l\">DSM MAE reg. (m)</th><td>{}</td></tr><tr><th class=\"l\">initial DSM MAE reg. "
        "(m)</th><td>{}</td></tr><tr><th class=\"l\">training-view PSNR after (dB)</th><td>{}</td></tr><tr><th "
        "class=\"l\">images</th><td>{}</td></tr><tr><th class=\"l\">surfels</th><td>{}</td></tr></table>\n",
        Number(m, "mae_reg_m"), Number(m, "init_mae_reg_m"), Number(m, "psnr_after_db", "{:.2f}"),
        m.value("images", 0), m.value("surfels", 0));
    body += DsmSection(out, m, dir);
    body += ViewsSection(out, m, dir);
    body += NovelSection(out, dir);
    body += HeldOutSection(out, dir);
    body += StereoSection(out);
    body += TimingsSection(out);
    body += ConfigSection(out);
    return Page("satsplat reconstruction report", body);
  });
}

fs::path WriteRegionalReport(const fs::path& out) {
  const json status = ReadJson(out / "status.json");
  const fs::path plan_path = out / "plan.json";
  if (!fs::exists(plan_path)) FailFile(out.string(), "is not a run folder (no plan.json)");
  const json plan = ReadJson(plan_path);
  if (!plan.contains("rows") || !plan.contains("cols") || !plan.contains("tiles") || !plan["tiles"].is_array())
    FailFile(plan_path.string(), "has no rows, cols or tiles");
  return WriteReportFolder(out, [&](const fs::path&) {
    std::map<std::string, json> state;
    for (const auto& t : status.value("tiles", json::array())) state[t.value("id", "")] = t;
    // The scores of the tiles that finished: their DSM MAE against the truth, where there is one.
    std::map<std::string, double> mae;
    for (const auto& t : plan["tiles"]) {
      const std::string id = t.value("id", "");
      const fs::path metrics = out / "tiles" / id / "metrics.json";
      if (!fs::exists(metrics)) continue;
      const json m = ReadJson(metrics);
      if (m.contains("mae_reg_m") && m["mae_reg_m"].is_number()) mae[id] = m["mae_reg_m"].get<double>();
    }
    double lo = 0, hi = 0;
    if (!mae.empty()) {
      lo = std::min_element(mae.begin(), mae.end(), [](auto& a, auto& b) { return a.second < b.second; })->second;
      hi = std::max_element(mae.begin(), mae.end(), [](auto& a, auto& b) { return a.second < b.second; })->second;
    }
    const int rows = plan["rows"].get<int>(), cols = plan["cols"].get<int>();
    std::vector<std::vector<std::string>> cells(
        std::size_t(std::max(rows, 0)), std::vector<std::string>(std::size_t(std::max(cols, 0)), "<td></td>"));
    for (const auto& t : plan["tiles"]) {
      const std::string id = t.value("id", "");
      const int r = t.value("row", -1), c = t.value("col", -1);
      if (r < 0 || c < 0 || r >= rows || c >= cols)
        FailFile(plan_path.string(), "tile '{}' is outside the grid", id);
      const std::string st = state.count(id) ? state[id].value("state", "pending") : "pending";
      const auto colour = StateColours().count(st) ? StateColours().at(st) : std::string("#ffffff");
      std::string score;
      if (mae.count(id)) {
        // The score's own swatch: the quicklooks' sequential ramp over the tiles' MAE range (light = worse).
        const auto rgb = io::SequentialColour(hi > lo ? (mae[id] - lo) / (hi - lo) : 0.5);
        score = fmt::format("<br><span style=\"background:rgb({},{},{});padding:0 .6em\">&nbsp;</span> {:.3f} m",
                            rgb[0], rgb[1], rgb[2], mae[id]);
      }
      std::string label = Escape(id);
      if (fs::exists(out / "tiles" / id / kReportDir / kReportPage))
        label = fmt::format("<a href=\"../tiles/{}/{}/{}\">{}</a>", Escape(id), kReportDir, kReportPage, label);
      cells[std::size_t(r)][std::size_t(c)] = fmt::format(
          "<td class=\"tile\" style=\"background:{}\">{}<br>{}{}</td>", colour, label, Escape(st), score);
    }
    std::string body = fmt::format("<p>Folder <code>{}</code>, status updated {}, report written {}.</p>\n",
                                   Escape(fs::absolute(out).lexically_normal().string()),
                                   Escape(status.value("updated", "")), NowUtc());
    body += "<h2>Tiles</h2>\n<p>";
    for (const auto& [name, colour] : StateColours()) {
      const int n = status.contains("counts") ? status["counts"].value(name, 0) : 0;
      body += fmt::format("<span style=\"background:{};padding:0 .5em;border:1px solid #ccc\">{} {}</span> ",
                          colour, name, n);
    }
    body += "</p>\n";
    if (mae.empty())
      body += Missing("No tile has a DSM score (no truth, or no tile finished).");
    else
      body += fmt::format("<p>Swatches: DSM MAE reg. from {:.3f} m (dark) to {:.3f} m (light).</p>\n", lo, hi);
    body += "<table>\n";
    for (const auto& row : cells) {
      body += "<tr>";
      for (const auto& cell : row) body += cell;
      body += "</tr>\n";
    }
    body += "</table>\n";
    if (fs::exists(out / "mosaic" / "mosaic.json")) {
      const json mj = ReadJson(out / "mosaic" / "mosaic.json");
      body += fmt::format("<h2>Mosaic</h2>\n<p>{} tiles used, {} missing.</p>\n",
                          mj.value("tiles_used", json::array()).size(),
                          mj.value("tiles_missing", json::array()).size());
    } else {
      body += "<h2>Mosaic</h2>\n" + Missing("No mosaic yet (`satsplat mosaic OUT`).");
    }
    body += ConfigSection(out);
    return Page("satsplat regional run report", body);
  });
}

fs::path WriteReport(const fs::path& out) {
  return DetectRunKind(out) == RunKind::kRegional ? WriteRegionalReport(out) : WriteTileReport(out);
}

std::vector<std::string> ImageSources(const std::string& html) {
  static const std::regex img(R"re(<img\b[^>]*\bsrc="([^"]*)")re", std::regex::icase);
  std::vector<std::string> out;
  for (auto it = std::sregex_iterator(html.begin(), html.end(), img); it != std::sregex_iterator(); ++it)
    out.push_back((*it)[1].str());
  return out;
}

}  // namespace satsplat::report
