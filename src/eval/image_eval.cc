#include "eval/image_eval.h"

#include <fmt/format.h>

#include <algorithm>
#include <cctype>
#include <cmath>

#include "eval/lpips.h"
#include "io/npy.h"
#include "util/error.h"
#include "util/memory.h"

namespace satsplat::eval {
namespace fs = std::filesystem;

namespace {

std::string LowerExtension(const fs::path& path) {
  std::string ext = path.extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(), [](unsigned char c) { return std::tolower(c); });
  return ext;
}

nlohmann::json Number(double v) { return std::isfinite(v) ? nlohmann::json(v) : nlohmann::json(nullptr); }

nlohmann::json ScoresJson(const ImageScores& s) {
  return {{"psnr_db", Number(s.psnr_db)},
          {"psnr_hist_db", Number(s.psnr_hist_db)},
          {"ssim", Number(s.ssim)},
          {"cw_ssim", Number(s.cw_ssim)}};
}

// Mean of the finite values; NaN when there are none, +inf when one is +inf (PSNR of identical images).
double MeanOf(const std::vector<double>& values) {
  double sum = 0;
  int n = 0;
  for (const double v : values) {
    if (std::isnan(v)) continue;
    sum += v;
    ++n;
  }
  return n == 0 ? std::numeric_limits<double>::quiet_NaN() : sum / n;
}

Eigen::MatrixXd ReadFeatures(const fs::path& path) {
  const io::NpyMatrix m = io::ReadNpyMatrix(path);
  if (m.rows < 2) FailFile(path.string(), "needs at least 2 embeddings (rows) for FID and CMMD, has {}", m.rows);
  if (m.cols < 1) FailFile(path.string(), "has embeddings of dimension 0");
  Eigen::MatrixXd x(m.rows, m.cols);
  for (std::int64_t r = 0; r < m.rows; ++r)
    for (std::int64_t c = 0; c < m.cols; ++c) {
      const double v = m.at(r, c);
      if (!std::isfinite(v)) FailFile(path.string(), "embedding {} has a non-finite value", r);
      x(r, c) = v;
    }
  return x;
}

std::string Fixed(double v, int digits) {
  if (std::isnan(v)) return "n/a";
  return std::isinf(v) ? (v > 0 ? "inf" : "-inf") : fmt::format("{:.{}f}", v, digits);
}

}  // namespace

bool IsImageFileName(const fs::path& path) {
  const std::string ext = LowerExtension(path);
  return ext == ".png" || ext == ".tif" || ext == ".tiff";
}

LoadedImage LoadScoredImage(const fs::path& path) {
  const io::RasterFile file(path);
  const std::string p = path.string();
  double scale = 1.0;
  switch (file.sample_type()) {
    case io::SampleType::kByte:
      scale = 1.0 / kByteFullScale;
      break;
    case io::SampleType::kUInt16:
      scale = 1.0 / kUInt16FullScale;
      break;
    case io::SampleType::kFloat32:
    case io::SampleType::kFloat64:
      break;
    default:
      FailFile(p, "unsupported sample type (expected 8-bit, 16-bit unsigned or floating point)");
  }
  const std::optional<double> nodata = file.nodata();
  LoadedImage out;
  io::Image raw = file.Read();
  const int w = raw.width, h = raw.height;
  const std::size_t n = static_cast<std::size_t>(w) * h;
  int colour_bands = raw.bands;
  const bool has_alpha = LowerExtension(path) == ".png" && (raw.bands == 2 || raw.bands == 4);
  if (has_alpha) colour_bands = raw.bands - 1;
  out.valid.assign(n, 1);
  for (int b = 0; b < raw.bands; ++b) {
    const float* v = raw.plane(b);
    for (std::size_t i = 0; i < n; ++i) {
      if (std::isnan(v[i]) || (nodata && static_cast<double>(v[i]) == *nodata)) out.valid[i] = 0;
      if (has_alpha && b == raw.bands - 1 && v[i] == 0.0f) out.valid[i] = 0;
    }
  }
  out.image = io::Image(w, h, colour_bands);
  for (int b = 0; b < colour_bands; ++b) {
    const float* src = raw.plane(b);
    float* dst = out.image.plane(b);
    for (std::size_t i = 0; i < n; ++i) dst[i] = static_cast<float>(src[i] * scale);
  }
  return out;
}

PixelMask LoadMaskImage(const fs::path& path, int width, int height) {
  const io::RasterFile file(path);
  if (file.width() != width || file.height() != height) {
    FailFile(path.string(), "mask is {} x {}, the image {} x {}", file.width(), file.height(), width, height);
  }
  const std::optional<double> nodata = file.nodata();
  const io::Image m = file.Read({1});
  PixelMask valid(static_cast<std::size_t>(width) * height, 0);
  for (std::size_t i = 0; i < valid.size(); ++i) {
    const float v = m.data[i];
    valid[i] = (v != 0.0f && !std::isnan(v) && !(nodata && static_cast<double>(v) == *nodata)) ? 1 : 0;
  }
  return valid;
}

ImageEvalReport EvaluateImageFolders(const ImageEvalInputs& inputs, const ImageMetricOptions& options,
                                     const MmdOptions& mmd) {
  options.Check();
  mmd.Check();
  if (inputs.pred_features.has_value() != inputs.ref_features.has_value()) {
    Fail("--pred-features and --ref-features go together: give both or neither");
  }
  if (inputs.embed && inputs.pred_features) Fail("embeddings come from feature files or from a worker, not both");
  for (const fs::path* dir : {&inputs.pred_dir, &inputs.ref_dir}) {
    if (!fs::is_directory(*dir)) FailFile(dir->string(), "not a folder");
  }
  if (inputs.mask_dir && !fs::is_directory(*inputs.mask_dir)) FailFile(inputs.mask_dir->string(), "not a folder");
  std::optional<LpipsNet> lpips;
  if (inputs.lpips_weights) lpips = LoadLpipsNet(*inputs.lpips_weights);

  std::vector<std::string> names;
  for (const fs::directory_entry& e : fs::directory_iterator(inputs.pred_dir)) {
    if (e.is_regular_file() && IsImageFileName(e.path())) names.push_back(e.path().filename().string());
  }
  if (names.empty()) FailFile(inputs.pred_dir.string(), "no images (.png, .tif, .tiff) in the prediction folder");
  std::sort(names.begin(), names.end());
  // Every pair is checked before anything is scored, so a missing file is reported at once.
  for (const std::string& name : names) {
    const fs::path ref = inputs.ref_dir / name;
    if (!fs::is_regular_file(ref)) {
      FailFile((inputs.pred_dir / name).string(), "no reference image {}", ref.string());
    }
    if (inputs.mask_dir && !fs::is_regular_file(*inputs.mask_dir / name)) {
      FailFile((inputs.pred_dir / name).string(), "no mask {}", (*inputs.mask_dir / name).string());
    }
  }

  ImageEvalReport report;
  std::vector<std::vector<float>> pred_embeddings, ref_embeddings;
  // One embedding of `image`, of the first one's length.
  auto embed = [&](LoadedImage image, const PixelMask& valid, const fs::path& path,
                   std::vector<std::vector<float>>& into) {
    image.valid = valid;
    std::vector<float> e = inputs.embed(image, path);
    const std::size_t want = pred_embeddings.empty() ? e.size() : pred_embeddings.front().size();
    if (e.empty() || e.size() != want) {
      FailFile(path.string(), "its embedding has {} values, the first image's {}", e.size(), want);
    }
    for (const float v : e) {
      if (!std::isfinite(v)) FailFile(path.string(), "its embedding has a non-finite value");
    }
    into.push_back(std::move(e));
  };
  if (inputs.embed && names.size() < 2) {
    Fail("{}: FID-CLIP and CMMD need at least 2 images a side, the folder has {}", inputs.pred_dir.string(),
         names.size());
  }
  for (const std::string& name : names) {
    const fs::path pred_path = inputs.pred_dir / name, ref_path = inputs.ref_dir / name;
    const LoadedImage pred = LoadScoredImage(pred_path);
    const LoadedImage ref = LoadScoredImage(ref_path);
    if (pred.image.width != ref.image.width || pred.image.height != ref.image.height) {
      FailFile(pred_path.string(), "is {} x {} px, its reference {} is {} x {} px", pred.image.width,
               pred.image.height, ref_path.string(), ref.image.width, ref.image.height);
    }
    if (pred.image.bands != ref.image.bands) {
      FailFile(pred_path.string(), "has {} colour bands, its reference {} has {}", pred.image.bands,
               ref_path.string(), ref.image.bands);
    }
    PixelMask valid(pred.valid.size());
    for (std::size_t i = 0; i < valid.size(); ++i) valid[i] = pred.valid[i] && ref.valid[i];
    if (inputs.mask_dir) {
      const fs::path mask_path = *inputs.mask_dir / name;
      const PixelMask mask = LoadMaskImage(mask_path, pred.image.width, pred.image.height);
      for (std::size_t i = 0; i < valid.size(); ++i) valid[i] = valid[i] && mask[i];
    }
    if (std::count(valid.begin(), valid.end(), 1) == 0) {
      FailFile(pred_path.string(), "no pixel is valid in both the prediction and its reference (nodata or mask)");
    }
    NamedImageScores scored{name, ScoreImage(pred.image, ref.image, valid, options), std::nullopt, {}};
    if (lpips) {
      CheckAllocation(pred_path.string(), LpipsWorkingBytes(pred.image.width, pred.image.height), "LPIPS");
      try {
        scored.lpips = Lpips(*lpips, pred.image, ref.image, valid);
      } catch (const FileError&) {
        throw;
      } catch (const Error& e) {
        FailFile(pred_path.string(), "{}", e.what());
      }
    }
    if (inputs.cw_ssim_levels) scored.cw_ssim_levels = CwSsimLevels(pred.image, ref.image, valid, options.cw_ssim);
    report.images.push_back(std::move(scored));
    if (inputs.embed) {
      embed(pred, valid, pred_path, pred_embeddings);
      embed(ref, valid, ref_path, ref_embeddings);
    }
  }

  std::vector<double> psnr, hist, ssim, cw;
  for (const NamedImageScores& s : report.images) {
    psnr.push_back(s.scores.psnr_db);
    hist.push_back(s.scores.psnr_hist_db);
    ssim.push_back(s.scores.ssim);
    cw.push_back(s.scores.cw_ssim);
    report.mean.valid_pixels += s.scores.valid_pixels;
  }
  report.mean.psnr_db = MeanOf(psnr);
  report.mean.psnr_hist_db = MeanOf(hist);
  report.mean.ssim = MeanOf(ssim);
  report.mean.cw_ssim = MeanOf(cw);
  if (lpips) {
    std::vector<double> values;
    for (const NamedImageScores& s : report.images) values.push_back(*s.lpips);
    report.mean_lpips = MeanOf(values);
  }
  if (inputs.cw_ssim_levels) {
    report.mean_cw_ssim_levels.resize(std::size_t(options.cw_ssim.levels));
    for (std::size_t l = 0; l < report.mean_cw_ssim_levels.size(); ++l) {
      std::vector<double> index, ratio;
      for (const NamedImageScores& s : report.images) {
        index.push_back(s.cw_ssim_levels[l].index);
        ratio.push_back(s.cw_ssim_levels[l].energy_ratio);
      }
      report.mean_cw_ssim_levels[l] = {MeanOf(index), MeanOf(ratio)};
    }
  }

  // The two embedding sets: from the feature files or from `embed`.
  Eigen::MatrixXd x, y;
  if (inputs.pred_features) {
    x = ReadFeatures(*inputs.pred_features);
    y = ReadFeatures(*inputs.ref_features);
    if (x.cols() != y.cols()) {
      FailFile(inputs.pred_features->string(), "has embeddings of dimension {}, {} has {}", x.cols(),
               inputs.ref_features->string(), y.cols());
    }
  } else if (inputs.embed) {
    auto matrix = [](const std::vector<std::vector<float>>& rows) {
      Eigen::MatrixXd m(static_cast<Eigen::Index>(rows.size()), static_cast<Eigen::Index>(rows.front().size()));
      for (std::size_t r = 0; r < rows.size(); ++r)
        for (std::size_t c = 0; c < rows[r].size(); ++c) m(Eigen::Index(r), Eigen::Index(c)) = rows[r][c];
      return m;
    };
    x = matrix(pred_embeddings);
    y = matrix(ref_embeddings);
  }
  if (x.size() > 0) {
    report.pred_features = x.rows();
    report.ref_features = y.rows();
    report.fid_clip = FrechetDistance(x, y);
    report.cmmd = Mmd(x, y, mmd);
  }
  return report;
}

nlohmann::json LevelsJson(const std::vector<CwSsimLevelScore>& levels) {
  nlohmann::json out = nlohmann::json::array();
  for (std::size_t l = 0; l < levels.size(); ++l)
    out.push_back(
        {{"level", l}, {"index", Number(levels[l].index)}, {"energy_ratio", Number(levels[l].energy_ratio)}});
  return out;
}

nlohmann::json ToJson(const ImageEvalReport& report) {
  nlohmann::json images = nlohmann::json::array();
  for (const NamedImageScores& s : report.images) {
    nlohmann::json j = {{"name", s.name}};
    j.update(ScoresJson(s.scores));
    if (s.lpips) j["lpips"] = Number(*s.lpips);
    if (!s.cw_ssim_levels.empty()) j["cw_ssim_levels"] = LevelsJson(s.cw_ssim_levels);
    j["valid_pixels"] = s.scores.valid_pixels;
    images.push_back(j);
  }
  nlohmann::json out = {{"images", images}, {"mean", ScoresJson(report.mean)}};
  if (report.mean_lpips) out["mean"]["lpips"] = Number(*report.mean_lpips);
  if (!report.mean_cw_ssim_levels.empty()) out["mean"]["cw_ssim_levels"] = LevelsJson(report.mean_cw_ssim_levels);
  // The set metrics at the top and, as the per-image metrics' summary, in "mean" too.
  if (report.fid_clip) out["fid_clip"] = out["mean"]["fid_clip"] = Number(*report.fid_clip);
  if (report.cmmd) out["cmmd"] = out["mean"]["cmmd"] = Number(*report.cmmd);
  if (report.fid_clip || report.cmmd) {
    out["features"] = {{"pred", report.pred_features}, {"ref", report.ref_features}};
  }
  return out;
}

std::string ToSummary(const ImageEvalReport& report) {
  std::string s =
      fmt::format("eval images: {} image{}, PSNR {} dB, PSNR(hist) {} dB, SSIM {}, CW-SSIM {}",
                  report.images.size(), report.images.size() == 1 ? "" : "s", Fixed(report.mean.psnr_db, 2),
                  Fixed(report.mean.psnr_hist_db, 2), Fixed(report.mean.ssim, 4), Fixed(report.mean.cw_ssim, 4));
  if (report.mean_lpips) s += fmt::format(", LPIPS {}", Fixed(*report.mean_lpips, 4));
  if (report.fid_clip) s += fmt::format(", FID-CLIP {}", Fixed(*report.fid_clip, 3));
  if (report.cmmd) s += fmt::format(", CMMD {}", Fixed(*report.cmmd, 4));
  return s;
}

}  // namespace satsplat::eval
